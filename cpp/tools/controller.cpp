// elmcal-controller: emulates the controller-side compensation loop.
// Loads a robot (URDF or preset) and an elmcal model file, reads target poses
// (CSV file or stdin, one pose per line: x_mm,y_mm,z_mm[,e1_deg,e2_deg,e3_deg] in
// the user frame), runs Compensator::update once per cycle at a fixed period (or
// as fast as possible) and emits joint commands as CSV. Reports latency
// p50/p99/max, deadline misses and status counts; with --twin thesis also the
// error the twin reaches before (nominal IK) and after (compensated).
#include "atomic_file.hpp"  // cpp/src: the core's atomic writer

#include <elmcal/compensator.hpp>
#include <elmcal/error.hpp>

#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

using namespace elmcal;
using Clock = std::chrono::steady_clock;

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
    "  --max-correction MM    bound on each correction (default 10)\n"
    "  --policy skip|clamp    outside the model's domain (default skip)\n"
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

struct Target {
  int line;
  Transform T;
  bool has_seed = false;
  Vector6 q_seed = Vector6::Zero();  // from j1_deg..j6_deg columns: the intended configuration [rad]
};

// Column positions of x, y, z (and e1, e2, e3 when >= 0) in a line; positional by default.
struct Columns {
  int xyz[3] = {0, 1, 2};
  int e[3] = {3, 4, 5};
  int j[6] = {-1, -1, -1, -1, -1, -1};  // j1_deg..j6_deg: the IK seed of that target
  bool named = false;
};

// Parses one target line; returns false with a reason for a bad line.
bool parse_line(const std::string& raw, const double* ori, const Columns& cols, Target& t, std::string& why) {
  Transform& T = t.T;
  std::vector<double> v;
  std::stringstream ss(raw);
  std::string tok;
  while (std::getline(ss, tok, ',')) {
    const auto b = tok.find_first_not_of(" \t\r");
    if (b == std::string::npos) {
      why = "empty field";
      return false;
    }
    char* end = nullptr;
    const double x = std::strtod(tok.c_str() + b, &end);
    if (end == tok.c_str() + b || (*end != '\0' && std::strspn(end, " \t\r") != std::strlen(end))) {
      why = "'" + tok + "' is not a number";
      return false;
    }
    if (!std::isfinite(x)) {
      why = "'" + tok + "' is not finite";
      return false;
    }
    v.push_back(x);
  }
  if (cols.named) {
    const int need = std::max({cols.xyz[0], cols.xyz[1], cols.xyz[2], cols.e[0], cols.e[1], cols.e[2]}) + 1;
    if (static_cast<int>(v.size()) < need) {
      why = std::to_string(v.size()) + " values, the header names at least " + std::to_string(need);
      return false;
    }
    const bool has_e = cols.e[0] >= 0;
    if (cols.j[0] >= 0) {
      const int need_j = *std::max_element(cols.j, cols.j + 6) + 1;
      if (static_cast<int>(v.size()) < need_j) {
        why = std::to_string(v.size()) + " values, the header names at least " + std::to_string(need_j);
        return false;
      }
      for (int k = 0; k < 6; ++k) t.q_seed[k] = v[static_cast<std::size_t>(cols.j[k])] * M_PI / 180.0;
      t.has_seed = true;
    }
    T = comau::pos_to_transform({v[static_cast<std::size_t>(cols.xyz[0])], v[static_cast<std::size_t>(cols.xyz[1])],
                                 v[static_cast<std::size_t>(cols.xyz[2])],
                                 has_e ? v[static_cast<std::size_t>(cols.e[0])] : ori[0],
                                 has_e ? v[static_cast<std::size_t>(cols.e[1])] : ori[1],
                                 has_e ? v[static_cast<std::size_t>(cols.e[2])] : ori[2], ""});
    return true;
  }
  if (v.size() != 3 && v.size() != 6) {
    why = std::to_string(v.size()) + " values, expected 3 (x,y,z) or 6 (x,y,z,e1,e2,e3)";
    return false;
  }
  T = comau::pos_to_transform({v[0], v[1], v[2], v.size() == 6 ? v[3] : ori[0], v.size() == 6 ? v[4] : ori[1],
                               v.size() == 6 ? v[5] : ori[2], ""});
  return true;
}

double pct(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * (v.size() - 1) + 0.5))];
}

}  // namespace

int main(int argc, char** argv) {
  std::string robot_name, urdf, model, targets = "-", output = "-", twin, cnfg = "W", policy = "skip";
  std::vector<double> uframe{0, 0, 0, 0, 0, 30}, ori{0, 90, 0};
  double cycle_ms = 2.0, max_corr_mm = CompensatorOptions{}.max_correction_m * 1000.0;  // the library's default
  bool fast = false, json = false, rt = false, uframe_given = false, cnfg_given = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto val = [&]() -> std::string {
      if (i + 1 >= argc) die(a + " needs a value\n" + kUsage);
      return argv[++i];
    };
    if (a == "--robot") robot_name = val();
    else if (a == "--urdf") urdf = val();
    else if (a == "--model") model = val();
    else if (a == "--targets") targets = val();
    else if (a == "--output") output = val();
    else if (a == "--uframe") uframe = numbers(val(), "--uframe", 6), uframe_given = true;
    else if (a == "--orientation") ori = numbers(val(), "--orientation", 3);
    else if (a == "--cnfg") cnfg = val(), cnfg_given = true;
    else if (a == "--cycle-ms") cycle_ms = numbers(val(), "--cycle-ms", 1)[0];
    else if (a == "--max-correction") max_corr_mm = numbers(val(), "--max-correction", 1)[0];
    else if (a == "--policy") policy = val();
    else if (a == "--twin") twin = val();
    else if (a == "--fast") fast = true;
    else if (a == "--json") json = true;
    else if (a == "--rt") rt = true;
    else if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else die("unknown option '" + a + "'\n" + kUsage);
  }
  if (model.empty() || (!robot_name.empty() && !urdf.empty())) die(std::string("need --model and at most one of --robot/--urdf\n") + kUsage);
  if (!fast && cycle_ms < 0.4) die("--cycle-ms must be at least 0.4, got " + std::to_string(cycle_ms));
  if (policy != "skip" && policy != "clamp") die("--policy must be skip or clamp, got '" + policy + "'");
  if (!twin.empty() && twin != "thesis") die("--twin: only 'thesis' is built into the C++ tool (the Python twins: elmcal validate)");

  try {
    std::shared_ptr<const RobotModel> given;
    if (!robot_name.empty() || !urdf.empty())
      given = std::make_shared<const RobotModel>(robot_name.empty() ? RobotModel::from_urdf_file(urdf)
                                                                    : RobotModel::preset(robot_name));
    const Transform T_uf = comau::pos_to_transform({uframe[0], uframe[1], uframe[2], uframe[3], uframe[4], uframe[5], ""});
    CompensatorOptions opt;
    opt.max_correction_m = max_corr_mm / 1000.0;
    opt.policy = policy == "clamp" ? DomainPolicy::Clamp : DomainPolicy::Skip;
    // A calibration file carries its robot and cell (--robot only checks the digest; --uframe/--cnfg
    // override the cell); an error model of `elmcal fit` takes them from the options.
    Compensator comp = Compensator::from_model_file(model, opt, given, given ? given->T_world_base() * T_uf : T_uf, cnfg);
    if (uframe_given || cnfg_given) {
      CalibrationCell cell = comp.calibration().cell();
      if (uframe_given) {
        cell.targets_in_measurement_frame = false;
        cell.T_base_uframe = T_uf;
      }
      if (cnfg_given) cell.cnfg = cnfg;
      comp = Compensator(comp.calibration().with_cell(cell), opt);
    }
    const std::shared_ptr<const RobotModel> robot = std::make_shared<const RobotModel>(comp.robot());
    const Transform T_world_uf = comp.T_world_frame();
    const comau::Config cfg = comau::parse_cnfg(comp.calibration().cell().cnfg);
    std::unique_ptr<AnalyticIK> aik;
    try {
      aik = std::make_unique<AnalyticIK>(*robot);
    } catch (const KinematicsError&) {
    }

    // Read the targets (before the loop: the loop itself does no I/O).
    std::ifstream file;
    if (targets != "-") {
      file.open(targets);
      if (!file) die("cannot open targets file '" + targets + "'");
    }
    std::istream& in = targets == "-" ? std::cin : file;
    std::vector<Target> poses;
    std::string line;
    int no = 0, bad = 0;
    bool header_seen = false;
    Columns cols;
    while (std::getline(in, line)) {
      ++no;
      const auto b = line.find_first_not_of(" \t\r");
      if (b == std::string::npos || line[b] == '#') continue;
      if (poses.empty() && bad == 0 && !header_seen && std::isalpha(static_cast<unsigned char>(line[b]))) {
        // Header: pick x_mm, y_mm, z_mm (and e1_deg, e2_deg, e3_deg) by name, e.g. a measurement CSV.
        header_seen = true;
        std::vector<std::string> names;
        std::stringstream hs(line);
        std::string tok;
        while (std::getline(hs, tok, ',')) {
          const auto f = tok.find_first_not_of(" \t\r"), l = tok.find_last_not_of(" \t\r");
          names.push_back(f == std::string::npos ? "" : tok.substr(f, l - f + 1));
        }
        auto col = [&](const char* n) {
          const auto it = std::find(names.begin(), names.end(), n);
          return it == names.end() ? -1 : static_cast<int>(it - names.begin());
        };
        cols.named = true;
        const char* xyz[3] = {"x_mm", "y_mm", "z_mm"};
        const char* eul[3] = {"e1_deg", "e2_deg", "e3_deg"};
        for (int k = 0; k < 3; ++k) {
          cols.xyz[k] = col(xyz[k]);
          if (cols.xyz[k] < 0) die("targets line " + std::to_string(no) + ": the header has no column '" + xyz[k] + "'");
          cols.e[k] = col(eul[k]);
        }
        int nj = 0;
        for (int k = 0; k < 6; ++k) nj += (cols.j[k] = col(("j" + std::to_string(k + 1) + "_deg").c_str())) >= 0;
        if (nj != 0 && nj != 6) die("targets line " + std::to_string(no) + ": j1_deg..j6_deg must come together");
        if ((cols.e[0] < 0) != (cols.e[1] < 0) || (cols.e[0] < 0) != (cols.e[2] < 0))
          die("targets line " + std::to_string(no) + ": e1_deg, e2_deg, e3_deg must come together");
        continue;
      }
      Target t{no, Transform::Identity()};
      std::string why;
      if (!parse_line(line, ori.data(), cols, t, why)) {
        std::fprintf(stderr, "elmcal-controller: line %d skipped: %s\n", no, why.c_str());
        ++bad;
        continue;
      }
      poses.push_back(t);
    }
    const std::size_t n = poses.size();
    std::vector<CompensatorOutput> outs(n);
    std::vector<CompStatus> st(n);
    std::vector<double> latency(n), wake_late(n);
    Vector6 seed;
    if (n > 0 && poses[0].has_seed) {
      seed = poses[0].q_seed;
    } else if (n > 0) {  // the first seed, before the loop: closed form with the cell's cnfg, or numerical IK
      if (aik) {
        if (aik->solve(T_world_uf * poses[0].T, cfg, seed) != IkStatus::Ok) seed.setZero();
      } else {
        const NumericIkResult r0 = NumericIK(*robot).solve(T_world_uf * poses[0].T, Vector6::Zero());
        if (r0.status == IkStatus::Ok) seed = r0.q;
      }
    }
    std::string sched = "normal scheduling";
    if (rt) {
      sched_param sp{};
      sp.sched_priority = 80;
      const bool fifo = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
      const bool locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
      prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0);
      sched = std::string(fifo ? "SCHED_FIFO 80" : "SCHED_FIFO refused") + (locked ? ", memory locked" : ", mlockall refused");
    }
    const auto period = std::chrono::duration<double, std::milli>(cycle_ms);
    int misses = 0;
    auto next = Clock::now();
    for (std::size_t i = 0; i < n; ++i) {
      if (!fast) {
        next += std::chrono::duration_cast<Clock::duration>(period);
        std::this_thread::sleep_until(next);
      }
      const auto t0 = Clock::now();
      CompensatorInput ci;
      ci.T_frame_target = poses[i].T;
      ci.q_seed = poses[i].has_seed ? poses[i].q_seed : seed;
      st[i] = comp.update(ci, outs[i]);
      const auto t1 = Clock::now();
      latency[i] = std::chrono::duration<double, std::micro>(t1 - t0).count();
      if (!fast) {
        wake_late[i] = std::chrono::duration<double, std::micro>(t0 - next).count();
        if (t1 - next > std::chrono::duration_cast<Clock::duration>(period)) ++misses;
      }
      if (st[i] != CompStatus::Unreachable && st[i] != CompStatus::InvalidInput) seed = outs[i].q_command;
    }

    // Output: joint commands.
    std::ostringstream csv;
    csv << "line,status,j1_deg,j2_deg,j3_deg,j4_deg,j5_deg,j6_deg,x_mm,y_mm,z_mm,iterations,calc_us\n";
    csv.setf(std::ios::fixed);
    for (std::size_t i = 0; i < n; ++i) {
      csv << poses[i].line << "," << to_string(st[i]);
      csv.precision(6);
      for (int j = 0; j < 6; ++j) csv << "," << outs[i].q_command[j] * 180.0 / M_PI;
      for (int j = 0; j < 3; ++j) csv << "," << outs[i].T_frame_command.translation()[j] * 1000.0;
      csv.precision(3);
      csv << "," << outs[i].iterations << "," << outs[i].calculation_duration_us << "\n";
    }
    if (output == "-") {
      if (!json) std::fputs(csv.str().c_str(), stdout);
    } else {
      detail::write_file_atomic(output, csv.str(), "commands file");  // the core's one atomic writer
    }

    // Stats.
    std::map<std::string, int> counts;
    for (CompStatus s : st) ++counts[to_string(s)];
    if (bad) counts["bad_line"] = bad;
    double b_mean = 0, b_max = 0, a_mean = 0, a_max = 0;
    int n_err = 0;
    if (!twin.empty()) {
      const RobotModel real = robot->perturbed(GeometricPerturbation::thesis());
      for (std::size_t i = 0; i < n; ++i) {
        Vector6 q0;
        if (st[i] == CompStatus::Unreachable || !aik || aik->solve(T_world_uf * poses[i].T, cfg, q0) != IkStatus::Ok) continue;
        const Vector3 p = poses[i].T.translation();
        const double eb = ((T_world_uf.inverse() * real.fk(q0)).translation() - p).norm() * 1000.0;
        const double ea = ((T_world_uf.inverse() * real.fk(outs[i].q_command)).translation() - p).norm() * 1000.0;
        b_mean += eb;
        a_mean += ea;
        b_max = std::max(b_max, eb);
        a_max = std::max(a_max, ea);
        ++n_err;
      }
      if (n_err) {
        b_mean /= n_err;
        a_mean /= n_err;
      }
    }
    FILE* o = json || output != "-" ? stdout : stderr;
    if (json) {
      std::fprintf(o, "{\"cycles\": %zu, \"cycle_ms\": %s, \"latency_us\": {\"p50\": %.3f, \"p99\": %.3f, \"max\": %.3f}, "
                      "\"deadline_misses\": %d, \"scheduling\": \"%s\", \"status\": {",
                   n, fast ? "null" : std::to_string(cycle_ms).c_str(), pct(latency, 0.5), pct(latency, 0.99),
                   n ? *std::max_element(latency.begin(), latency.end()) : 0.0, misses, sched.c_str());
      bool first = true;
      for (const auto& kv : counts) {
        std::fprintf(o, "%s\"%s\": %d", first ? "" : ", ", kv.first.c_str(), kv.second);
        first = false;
      }
      std::fprintf(o, "}");
      if (n_err)
        std::fprintf(o, ", \"error_mm\": {\"before\": {\"mean\": %.6f, \"max\": %.6f}, \"after\": {\"mean\": %.6f, \"max\": %.6f}}",
                     b_mean, b_max, a_mean, a_max);
      std::fprintf(o, "}\n");
    } else {
      std::fprintf(o, "elmcal-controller: %zu cycles (%s), latency p50 %.3f us, p99 %.3f us, max %.3f us; "
                      "deadline misses %d; wake-up lateness p99 %.1f us; %s\n",
                   n, fast ? "as fast as possible" : ("cycle " + std::to_string(cycle_ms) + " ms").c_str(),
                   pct(latency, 0.5), pct(latency, 0.99), n ? *std::max_element(latency.begin(), latency.end()) : 0.0,
                   misses, pct(wake_late, 0.99), sched.c_str());
      std::fprintf(o, "  status:");
      for (const auto& kv : counts) std::fprintf(o, " %s %d", kv.first.c_str(), kv.second);
      std::fprintf(o, "\n");
      if (n_err)
        std::fprintf(o, "  twin '%s': error before mean %.4f max %.4f mm, after mean %.4f max %.4f mm\n", twin.c_str(),
                     b_mean, b_max, a_mean, a_max);
    }
    return 0;
  } catch (const Error& e) {
    die(e.what());
  }
}
