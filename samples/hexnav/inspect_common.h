#pragma once
// What the inspection commands (`hexnav observe`, `collide`, `rollout`)
// share: bounds on their settings, number formatting and option validators.
#include <CLI/CLI.hpp>

#include <cstdint>
#include <string>

#include "core/vec2.h"
#include "obs/obs_config.h"

namespace hexnav::cli {

// Bounds that keep a command's output and memory sane, beyond the
// settings' own ranges (env/settings.h): triangle slots per observation,
// raster sides, the cell scale.
inline constexpr int64_t kMaxHexSlots = int64_t(1) << 24;   // M * K_cell
inline constexpr int kMaxRasterSide = 1024;                 // G, P
inline constexpr double kMinScale = 1e-6, kMaxScale = 1e3;  // s, rho (features divide by s^2)

// "%.9g": round-trips float32.
std::string number_text(double v);
// A float32 setting as people write it (0.15, not 0.150000006).
std::string label_number(float v);
// "(x, y)" with number_text.
std::string point_text(Vec2 p);

// The whole of `text` as a decimal number.
bool parse_double(const std::string& text, double* v);
// A finite decimal number (CLI11 alone accepts "nan" and "inf").
CLI::Validator finite_number_validator();
// A length scale (s, rho): finite, > 0, within [kMinScale, kMaxScale].
CLI::Validator scale_validator();

// --s, --R, --M, --K of a HEX observation into *hex (help and ranges from
// env/settings.h; s also within the command's scale bounds).
void add_hex_options(CLI::App* cmd, HexConfig* hex);
// Throws CLI::ValidationError where M * K_cell is over kMaxHexSlots.
void check_hex_slots(const HexConfig& hex);

}  // namespace hexnav::cli
