// Fuzz target: the two JSON file readers (elmcal-calibration and elmcal-model). Any input must
// either load or throw elmcal::Error; anything else (another exception, a crash, a sanitizer
// report) is a finding.
#include <elmcal/calibration/calibration.hpp>
#include <elmcal/core/error.hpp>
#include <elmcal/elm/model_file.hpp>

#include <cstddef>
#include <cstdint>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const auto cal = elmcal::Calibration::from_json(text, "fuzz");
    const double q[6] = {0.1, -0.2, 0.3, 0.0, 0.5, 0.0};
    if (cal->dof() == 6) (void)cal->predict_base(q, elmcal::DomainPolicy::Clamp);
  } catch (const elmcal::Error&) {
  }
  try {
    elmcal::ModelMeta meta;
    elmcal::model_from_json(text, &meta, "fuzz");
  } catch (const elmcal::Error&) {
  }
  return 0;
}
