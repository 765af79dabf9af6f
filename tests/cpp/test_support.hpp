#pragma once
// Shared helpers of the C++ tests: an allocation counter (global operator new is
// replaced in test_robot_model.cpp for the whole test binary)
// and the thesis's Appendix A pairs.
#include <elmcal/core/types.hpp>

#include <atomic>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace elmcal_test {

// Number of calls to global operator new since the program started.
long allocation_count();

struct AppendixPair {
  int point;
  elmcal::Vector6 q_deg;
  double pos[6];
  std::string cnfg;
};

inline std::vector<AppendixPair> appendix_a() {
  std::ifstream in(std::string(ELMCAL_TEST_DATA) + "/appendix_a.csv");
  std::vector<AppendixPair> out;
  std::string line;
  bool header = true;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (header) {
      header = false;
      continue;
    }
    std::stringstream ss(line);
    std::string f;
    std::vector<std::string> v;
    while (std::getline(ss, f, ',')) v.push_back(f);
    AppendixPair p;
    p.point = std::stoi(v.at(0));
    for (int i = 0; i < 6; ++i) p.q_deg[i] = std::stod(v.at(1 + i));
    for (int i = 0; i < 6; ++i) p.pos[i] = std::stod(v.at(7 + i));
    p.cnfg = v.at(13);
    out.push_back(p);
  }
  return out;
}

}  // namespace elmcal_test
