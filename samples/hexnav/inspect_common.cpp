#include "cli_common.h"
#include "inspect_common.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace hexnav::cli {

std::string number_text(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

std::string label_number(float v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", double(v));
  return buf;
}

std::string point_text(Vec2 p) { return "(" + number_text(p.x) + ", " + number_text(p.y) + ")"; }

bool parse_double(const std::string& text, double* v) {
  if (text.empty()) return false;
  char* end = nullptr;
  *v = std::strtod(text.c_str(), &end);
  return end == text.c_str() + text.size();
}

CLI::Validator finite_number_validator() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!parse_double(text, &v) || !std::isfinite(v)) return "\"" + text + "\" is not a finite number";
        return {};
      },
      "", "finite");
}

CLI::Validator scale_validator() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!parse_double(text, &v) || !std::isfinite(v) || !(v > 0)) {
          return "\"" + text + "\" must be a finite number > 0";
        }
        if (v < kMinScale || v > kMaxScale) {
          return text + " is outside [" + number_text(kMinScale) + ", " + number_text(kMaxScale) + "]";
        }
        return {};
      },
      "POSITIVE", "scale");
}

void add_hex_options(CLI::App* cmd, HexConfig* hex) {
  add_setting_option(cmd, "s", &hex->s)->check(scale_validator());
  add_setting_option(cmd, "R", &hex->R);
  add_setting_option(cmd, "M", &hex->M);
  add_setting_option(cmd, "K_cell", &hex->K_cell, "--K");
}

void check_hex_slots(const HexConfig& hex) {
  if (int64_t(hex.M) * hex.K_cell > kMaxHexSlots) {
    throw CLI::ValidationError("--M, --K", "M * K = " + std::to_string(int64_t(hex.M) * hex.K_cell) +
                                               " triangle slots is more than " + std::to_string(kMaxHexSlots));
  }
}

}  // namespace hexnav::cli
