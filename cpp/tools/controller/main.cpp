// elmcal-controller: emulates the controller-side compensation loop. Loads a calibration file
// (or an elmcal-model file with its robot), reads target poses (CSV file or stdin; targets.cpp),
// runs Compensator::update once per cycle at a fixed period or as fast as possible (loop.cpp) and
// emits joint commands as CSV with latency, deadline and status statistics (report.cpp).
// This file only parses the options, calls and prints.
#include "../../src/atomic_file.hpp"  // the core's one atomic writer (internal header)
#include "report.hpp"

#include <elmcal/error.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

using namespace elmcal;
using namespace elmcal::controller;

namespace {

const char* kUsage =
    "usage: elmcal-controller --model CALIBRATION.json [--robot PRESET | --urdf FILE] [options]\n"
    "  --model FILE           a calibration file (elmcal calibrate/fit), or an elmcal-model file with --robot\n"
    "  --robot/--urdf         the robot: checked against a calibration file's digest\n"
    "  --targets FILE|-       target poses, one per line: x_mm,y_mm,z_mm[,e1,e2,e3] (default: stdin), or a CSV\n"
    "                         with a header naming x_mm,y_mm,z_mm[,e1_deg..][,j1_deg..j6_deg: the IK seed]\n"
    "  --uframe X,Y,Z,E1,E2,E3  user frame of the targets [mm, ZYZ deg] (default: the calibration's cell;\n"
    "                         for elmcal-model files 0,0,0,0,0,30)\n"
    "  --cnfg CNFG            configuration of the first IK seed (default: the calibration's cell, else W)\n"
    "  --orientation E1,E2,E3 TCP orientation when a line gives none (default 0,90,0)\n"
    "  --cycle-ms T           cycle time (default 2 like the C5G; >= 0.4), or --fast: as fast as possible\n"
    "  --max-correction MM    bound on each correction (default: the library's, 10)\n"
    "  --policy skip|clamp    outside a learned part's domain (default skip)\n"
    "  --twin thesis          also report the error a thesis twin reaches before/after\n"
    "  --output FILE          joint commands CSV (default stdout; '-' for stdout)\n"
    "  --json                 print the stats as one JSON object (commands then go to --output only)\n"
    "  --rt                   run the loop as SCHED_FIFO 80 with memory locked (needs root or CAP_SYS_NICE)\n";

[[noreturn]] void die(const std::string& msg, int code = 2) {
  std::fprintf(stderr, "elmcal-controller: error: %s\n", msg.c_str());
  std::exit(code);
}

std::vector<double> numbers(const std::string& text, const std::string& what, std::size_t n) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string tok;
  while (std::getline(ss, tok, ',')) {
    char* end = nullptr;
    const double x = std::strtod(tok.c_str(), &end);
    if (end == tok.c_str() || !std::isfinite(x)) die(what + ": '" + tok + "' is not a finite number");
    v.push_back(x);
  }
  if (v.size() != n) die(what + ": expected " + std::to_string(n) + " comma-separated values, got " + std::to_string(v.size()));
  return v;
}

struct Args {
  std::string robot_name, urdf, model, targets = "-", output = "-", twin, cnfg = "W", policy = "skip";
  std::vector<double> uframe{0, 0, 0, 0, 0, 30}, orientation{0, 90, 0};
  double max_corr_mm = CompensatorOptions{}.max_correction_m * 1000.0;  // the library's default
  LoopOptions loop;
  bool json = false, uframe_given = false, cnfg_given = false;
};

Args parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string o = argv[i];
    auto val = [&]() -> std::string {
      if (i + 1 >= argc) die(o + " needs a value\n" + kUsage);
      return argv[++i];
    };
    if (o == "--robot") a.robot_name = val();
    else if (o == "--urdf") a.urdf = val();
    else if (o == "--model") a.model = val();
    else if (o == "--targets") a.targets = val();
    else if (o == "--output") a.output = val();
    else if (o == "--uframe") a.uframe = numbers(val(), "--uframe", 6), a.uframe_given = true;
    else if (o == "--orientation") a.orientation = numbers(val(), "--orientation", 3);
    else if (o == "--cnfg") a.cnfg = val(), a.cnfg_given = true;
    else if (o == "--cycle-ms") a.loop.cycle_ms = numbers(val(), "--cycle-ms", 1)[0];
    else if (o == "--max-correction") a.max_corr_mm = numbers(val(), "--max-correction", 1)[0];
    else if (o == "--policy") a.policy = val();
    else if (o == "--twin") a.twin = val();
    else if (o == "--fast") a.loop.fast = true;
    else if (o == "--json") a.json = true;
    else if (o == "--rt") a.loop.rt = true;
    else if (o == "--help" || o == "-h") {
      std::fputs(kUsage, stdout);
      std::exit(0);
    } else die("unknown option '" + o + "'\n" + kUsage);
  }
  if (a.model.empty() || (!a.robot_name.empty() && !a.urdf.empty()))
    die(std::string("need --model and at most one of --robot/--urdf\n") + kUsage);
  if (!a.loop.fast && a.loop.cycle_ms < 0.4) die("--cycle-ms must be at least 0.4, got " + std::to_string(a.loop.cycle_ms));
  if (a.policy != "skip" && a.policy != "clamp") die("--policy must be skip or clamp, got '" + a.policy + "'");
  if (!a.twin.empty() && a.twin != "thesis") die("--twin: only 'thesis' is built into the C++ tool (the Python twins: elmcal validate)");
  return a;
}

// A calibration file carries its robot and cell (--robot only checks the digest; --uframe/--cnfg
// override the cell); an error model of `elmcal fit` takes them from the options.
Compensator make_compensator(const Args& a) {
  std::shared_ptr<const RobotModel> given;
  if (!a.robot_name.empty() || !a.urdf.empty())
    given = std::make_shared<const RobotModel>(a.robot_name.empty() ? RobotModel::from_urdf_file(a.urdf)
                                                                      : RobotModel::preset(a.robot_name));
  const std::vector<double>& u = a.uframe;
  const Transform T_uf = comau::pos_to_transform({u[0], u[1], u[2], u[3], u[4], u[5], ""});
  CompensatorOptions opt;
  opt.max_correction_m = a.max_corr_mm / 1000.0;
  opt.policy = a.policy == "clamp" ? DomainPolicy::Clamp : DomainPolicy::Skip;
  Compensator comp = Compensator::from_model_file(a.model, opt, given, given ? given->T_world_base() * T_uf : T_uf, a.cnfg);
  if (!a.uframe_given && !a.cnfg_given) return comp;
  CalibrationCell cell = comp.calibration().cell();
  if (a.uframe_given) {
    cell.targets_in_measurement_frame = false;
    cell.T_base_uframe = T_uf;
  }
  if (a.cnfg_given) cell.cnfg = a.cnfg;
  return Compensator(comp.calibration().with_cell(cell), opt);
}

TargetFile read(const Args& a) {
  if (a.targets == "-") return read_targets(std::cin, a.orientation.data());
  std::ifstream file(a.targets);
  if (!file) die("cannot open targets file '" + a.targets + "'");
  return read_targets(file, a.orientation.data());
}

}  // namespace

int main(int argc, char** argv) {
  const Args a = parse(argc, argv);
  try {
    const Compensator comp = make_compensator(a);
    const TargetFile tf = read(a);
    for (const BadLine& b : tf.bad)
      std::fprintf(stderr, "elmcal-controller: line %d skipped: %s\n", b.line, b.reason.c_str());
    if (tf.targets.empty())  // nothing to run: no output is written (an existing one is kept)
      die("no valid target in '" + a.targets + "'" + (tf.bad.empty() ? "" : " (" + std::to_string(tf.bad.size()) +
                                                       " bad line(s), see above)"));
    const LoopResult r = run_loop(comp, tf.targets, first_seed(comp, tf.targets), a.loop);
    const std::string csv = commands_csv(tf.targets, r);
    if (a.output != "-") detail::write_file_atomic(a.output, csv, "commands file");
    else if (!a.json) std::fputs(csv.c_str(), stdout);
    const Stats s = stats(r, a.loop, status_counts(r, tf.bad.size()),
                          a.twin.empty() ? TwinError{} : thesis_twin_error(comp, tf.targets, r));
    if (a.json) std::printf("%s\n", to_json(s).dump().c_str());
    else std::fputs(to_text(s).c_str(), a.output != "-" ? stdout : stderr);
    return 0;
  } catch (const Error& e) {
    die(e.what());
  }
}
