// elmcal-controller: emulates the controller-side compensation loop. Loads a calibration file
// (or an elmcal-model file with its robot), reads target poses (CSV file or stdin; targets.cpp),
// runs CompensationStream::next once per cycle at a fixed period or as fast as possible (loop.cpp:
// targets stream in and commands stream out) and emits joint commands as CSV with timing (the compensation alone, the whole cycle),
// deadline and status statistics (report.cpp).
// This file only parses the options, calls and prints.
#include "report.hpp"

#include <elmcal/core/atomic_file.hpp>
#include <elmcal/core/error.hpp>

#include <sys/stat.h>
#include <unistd.h>
#include <csignal>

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
    "  --robot/--urdf         the robot: checked against a calibration file's digest and chain\n"
    "  --base-link/--tip-link LINK  the chain of a URDF that is a tree (default: its root / single leaf)\n"
    "  --targets FILE|-       target poses, one per line: x_mm,y_mm,z_mm[,e1,e2,e3] (default: stdin), or a CSV\n"
    "                         with a header naming x_mm,y_mm,z_mm[,e1_deg..][,j1_deg..jn_deg: the IK seed;\n"
    "                         a prismatic joint's column is jN_mm]\n"
    "  --uframe X,Y,Z,E1,E2,E3  user frame of the targets [mm, ZYZ deg] (default: the calibration's cell;\n"
    "                         for elmcal-model files 0,0,0,0,0,30)\n"
    "  --cnfg CNFG            arm configuration (Comau flags S E W T4:n T6:n) of targets without a seed\n"
    "                         (default: the calibration's cell; for elmcal-model files W)\n"
    "  --orientation E1,E2,E3 TCP orientation [ZYZ deg] of targets that give none and no joints (default: the\n"
    "                         calibration's cell; with joints, their own orientation)\n"
    "  --cycle-ms T           cycle time (default 2 like the C5G; >= 0.4), or --fast: as fast as possible\n"
    "  --max-correction MM    bound on each correction (default: the library's, 10)\n"
    "  --policy skip|clamp    outside a learned part's domain (default skip)\n"
    "  --twin thesis          also report the error a thesis twin reaches before/after\n"
    "  --output FILE          joint commands CSV (default stdout; '-' for stdout); a row that is not ok,\n"
    "                         clamped or outside_domain has empty joint fields (nothing to execute)\n"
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
  std::string base_link, tip_link;  // a tree's chain (empty: root, single leaf)
  std::vector<double> uframe{0, 0, 0, 0, 0, 30}, orientation;
  double max_corr_mm = CompensatorOptions{}.max_correction_m * 1000.0;  // the library's default
  LoopOptions loop;
  bool json = false, uframe_given = false, cnfg_given = false;
};

// True when both paths name one existing file.
bool same_file(const std::string& a, const std::string& b) {
  struct stat sa {}, sb {};
  return ::stat(a.c_str(), &sa) == 0 && ::stat(b.c_str(), &sb) == 0 && sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}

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
    else if (o == "--base-link") a.base_link = val();
    else if (o == "--tip-link") a.tip_link = val();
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
  if ((!a.base_link.empty() || !a.tip_link.empty()) && a.robot_name.empty() && a.urdf.empty())
    die("--base-link/--tip-link name links of the robot's URDF: give --robot or --urdf too");
  if (!a.loop.fast && a.loop.cycle_ms < 0.4) die("--cycle-ms must be at least 0.4, got " + std::to_string(a.loop.cycle_ms));
  if (a.policy != "skip" && a.policy != "clamp") die("--policy must be skip or clamp, got '" + a.policy + "'");
  if (!a.twin.empty() && a.twin != "thesis") die("--twin: only 'thesis' is built into the C++ tool (the Python twins: elmcal validate)");
  if (a.cnfg_given) {
    try {
      comau::parse_cnfg(a.cnfg);  // named, as the CLI names it
    } catch (const Error& e) {
      die(std::string("--cnfg: ") + e.what());
    }
  }
  for (const std::string& in : {a.model, a.targets})  // an output that is an input would replace what it reads
    if (a.output != "-" && in != "-" && same_file(a.output, in))
      die("--output '" + a.output + "' is the input '" + in + "': refused (it would replace what it reads)");
  return a;
}

// A calibration file carries its robot and cell (--robot only checks the digest; --uframe/--cnfg
// override the cell); an error model of `elmcal fit` takes them from the options.
Compensator make_compensator(const Args& a) {
  std::shared_ptr<const RobotModel> given;
  if (!a.robot_name.empty() || !a.urdf.empty())
    given = std::make_shared<const RobotModel>(
        a.robot_name.empty() ? RobotModel::from_urdf_file(a.urdf, a.base_link, a.tip_link)
                             : RobotModel::from_urdf_string(RobotModel::preset(a.robot_name).urdf(), a.base_link, a.tip_link,
                                                            "preset '" + a.robot_name + "'"));
  const std::vector<double>& u = a.uframe;
  const Transform T_uf = comau::pos_to_transform({u[0], u[1], u[2], u[3], u[4], u[5], ""});
  CompensatorOptions opt;
  opt.max_correction_m = a.max_corr_mm / 1000.0;
  opt.policy = a.policy == "clamp" ? DomainPolicy::Clamp : DomainPolicy::Skip;
  Compensator comp = Compensator::from_model_file(a.model, opt, given, given ? given->T_world_base() * T_uf : T_uf, a.cnfg);
  if (!a.uframe_given && !a.cnfg_given && a.orientation.empty()) return comp;
  CalibrationCell cell = comp.calibration().cell();
  if (a.uframe_given) {
    cell.targets_in_measurement_frame = false;
    cell.T_base_uframe = T_uf;
  }
  if (a.cnfg_given) cell.cnfg = a.cnfg;
  if (!a.orientation.empty()) cell.orientation_zyz_deg = Vector3(a.orientation[0], a.orientation[1], a.orientation[2]);
  return Compensator(comp.calibration().with_cell(cell), opt);
}

}  // namespace

// SIGINT and SIGTERM end the loop at once without a partial commands file: the handler removes
// the temporary file (unlink is async-signal-safe) and exits 130 / 143; SIGXFSZ is ignored, so a
// write beyond the file-size limit fails with EFBIG, named, and the temporary file goes with it.
char g_temporary[4096] = {0};

extern "C" void on_signal(int sig) {
  if (g_temporary[0]) (void)::unlink(g_temporary);
  static const char msg[] = "\nelmcal-controller: interrupted\n";
  (void)!::write(2, msg, sizeof msg - 1);
  ::_exit(sig == SIGINT ? 130 : 143);
}

void handle_signals() {
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  ::sigaction(SIGINT, &sa, nullptr);
  ::sigaction(SIGTERM, &sa, nullptr);
  ::signal(SIGXFSZ, SIG_IGN);
}

// At most this many skipped lines are named one by one; the rest are counted.
constexpr int kMaxSkipMessages = 20;

int main(int argc, char** argv) {
  const Args a = parse(argc, argv);
  handle_signals();
  try {
    const Compensator comp = make_compensator(a);
    std::ifstream file;
    if (a.targets != "-") {
      file.open(a.targets);
      if (!file) die("cannot open targets file '" + a.targets + "'");
    }
    TargetReader reader(a.targets == "-" ? std::cin : file, comp.robot().joint_columns());
    std::unique_ptr<AtomicFile> out;  // the commands: one unit, committed when every cycle ran
    if (a.output != "-") {
      out = std::make_unique<AtomicFile>(a.output, "commands file");
      std::snprintf(g_temporary, sizeof g_temporary, "%s", out->temporary().c_str());
    }
    std::unique_ptr<ThesisTwin> twin;
    if (!a.twin.empty()) twin = std::make_unique<ThesisTwin>(comp);
    bool header = false;
    int skipped = 0;
    const VectorX units = comp.robot().joint_file_units();
    const LoopResult r = run_loop(
        comp, reader, a.loop,
        [&skipped](const BadLine& b) {
          if (++skipped <= kMaxSkipMessages) std::fprintf(stderr, "elmcal-controller: line %d skipped: %s\n", b.line, b.reason.c_str());
        },
        [&](const CycleResult& c) {
          std::string line = command_line(c, units);
          if (!header) line = commands_header(comp.robot()) + line, header = true;
          if (out) out->write(line);
          else if (!a.json) std::fputs(line.c_str(), stdout), std::fflush(stdout);  // downstream gets each command now
          if (twin) twin->add(c);
        });
    if (skipped > kMaxSkipMessages)
      std::fprintf(stderr, "elmcal-controller: ... and %d more line(s) skipped (%d in all)\n", skipped - kMaxSkipMessages,
                   skipped);
    if (r.cycles == 0)  // nothing ran: no output is written (an existing one is kept)
      die("no valid target in '" + a.targets + "'" + (r.bad_lines ? " (" + std::to_string(r.bad_lines) +
                                                       " bad line(s), see above)" : std::string()));
    if (out) {
      out->commit();
      g_temporary[0] = 0;
    }
    const Stats s = stats(r, a.loop, twin.get());
    if (a.json) std::printf("%s\n", to_json(s).dump().c_str());
    else std::fputs(to_text(s).c_str(), a.output != "-" ? stdout : stderr);
    return 0;
  } catch (const Error& e) {
    die(e.what());
  }
}
