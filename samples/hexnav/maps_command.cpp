#include "maps_command.h"

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "core/error.h"
#include "maps/components.h"
#include "maps/generators.h"
#include "maps/map_io.h"
#include "maps/stats.h"
#include "render/map_image.h"
#include "render/raster_image.h"

namespace hexnav::cli {
namespace {

// The paper's Table 3 (complex budget, 100 maps per generator).
struct PaperRow {
  const char* generator;
  MeanStd obstacle_triangles, free_triangles, obstacle_polygons;
  int p50, p90, p95, p99, max;
};
const PaperRow kPaperTable3[] = {
    {"forest", {109.3, 19.6}, {109.7, 37.9}, {8.9, 3.3}, 27, 37, 40, 50, 66},
    {"ruins", {183.5, 21.0}, {200.8, 23.9}, {13.7, 3.1}, 50, 73, 82, 96, 123},
    {"hex-forest", {51.0, 14.0}, {85.5, 20.7}, {9.5, 2.3}, 16, 23, 26, 32, 40},
    {"dungeon", {123.7, 10.4}, {69.1, 8.2}, {4.5, 1.5}, 20, 24, 25, 28, 35},
    {"city", {125.2, 4.8}, {186.4, 8.5}, {11.6, 1.3}, 25, 28, 29, 31, 34},
    {"office", {341.6, 12.0}, {364.2, 13.0}, {17.4, 3.4}, 54, 59, 61, 64, 71},
    {"maze", {235.3, 2.9}, {155.4, 5.9}, {36.0, 0.0}, 40, 42, 43, 44, 46},
    {"teotihuacan", {707.4, 198.7}, {498.5, 31.4}, {38.7, 5.3}, 201, 341, 395, 519, 753},
};

const PaperRow* paper_row(const std::string& generator) {
  for (const PaperRow& row : kPaperTable3) {
    if (generator == row.generator) return &row;
  }
  return nullptr;
}

std::string format(const char* fmt, double a) {
  char buf[64];
  std::snprintf(buf, sizeof buf, fmt, a);
  return buf;
}

std::string mean_std(MeanStd v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.1f ± %.1f", v.mean, v.std);
  return buf;
}

// Pads to `width` display columns (the ± sign is one column, two bytes).
std::string pad(const std::string& s, std::size_t width) {
  std::size_t columns = 0;
  for (unsigned char c : s) columns += (c & 0xC0) != 0x80;
  return columns >= width ? s : s + std::string(width - columns, ' ');
}

void append_float(std::string* out, float v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", double(v));
  *out += buf;
}

std::string triangles_json(const std::vector<Triangle>& triangles) {
  std::string out = "[";
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    const Triangle& tri = triangles[t];
    out += t ? ",\n  [" : "\n  [";
    const float v[6] = {tri.a.x, tri.a.y, tri.b.x, tri.b.y, tri.c.x, tri.c.y};
    for (int k = 0; k < 6; ++k) {
      if (k) out += ", ";
      append_float(&out, v[k]);
    }
    out += ']';
  }
  out += triangles.empty() ? "]" : "\n ]";
  return out;
}

std::size_t hole_count(const Map& map) {
  std::size_t holes = 0;
  for (const Polygon& p : map.geometry.obstacles) holes += p.holes.size();
  return holes;
}

std::string summary(const Map& map) {
  const ProcessedGeometry& g = map.geometry;
  const std::size_t holes = hole_count(map);
  const FreeComponents components = label_free_components(g.free_triangles);
  std::string areas;
  for (double a : components.area) {
    char text[32];
    std::snprintf(text, sizeof text, "%s%.4g", areas.empty() ? "" : ", ", a);
    areas += text;
  }
  return std::to_string(g.obstacles.size()) + " polygons" +
         (holes ? " (" + std::to_string(holes) + " holes)" : std::string()) + ", " +
         std::to_string(g.obstacle_triangles.size()) + " obstacle triangles, " +
         std::to_string(g.free_triangles.size()) + " free triangles, " + std::to_string(components.count()) +
         " free-space component" + (components.count() == 1 ? "" : "s") + " (area " + areas + ")";
}

// ------------------------------------------------------------ generate

struct GenerateOptions {
  std::string generator;
  uint64_t seed = 0;
  std::string budget = "complex";
  std::string output;
};

int run_generate(const GenerateOptions& o) {
  const Map map = generate_map(o.generator, o.seed, parse_budget(o.budget));
  save_map(map, o.output);
  std::cout << o.output << ": " << o.generator << " seed " << o.seed << " (" << o.budget << "): " << summary(map)
            << "\n";
  return kExitOk;
}

// ------------------------------------------------------------ validate / triangulate

int run_validate(const std::string& file) {
  const Map map = load_map(file);
  std::cout << file << ": valid: " << summary(map) << "\n";
  return kExitOk;
}

int run_triangulate(const std::string& file) {
  const Map map = load_map(file);
  std::string out = "{\"obstacle_triangles\": ";
  out += triangles_json(map.geometry.obstacle_triangles);
  out += ",\n \"free_triangles\": ";
  out += triangles_json(map.geometry.free_triangles);
  out += "}\n";
  std::cout << out;
  return kExitOk;
}

// ------------------------------------------------------------ stats

struct StatsOptions {
  std::string generator;
  int count = 100;
  std::string budget = "complex";
  bool json = false;
};

void print_stats_header(std::ostream& os, const StatsOptions& o) {
  os << "hexnav maps stats: " << o.count << (o.count == 1 ? " map" : " maps") << " per generator (seeds 0.."
     << o.count - 1 << "), budget " << o.budget << "; per-cell density under HEX s = 0.15, R = 3, K_cell = 64\n"
     << "(paper: Table 3 of the HEX-PMA paper, complex budget, 100 maps)\n\n";
  os << pad("generator", 13) << pad("source", 8) << pad("obstacle tris", 16) << pad("free tris", 16)
     << pad("polygons", 13) << pad("p50", 6) << pad("p90", 6) << pad("p95", 6) << pad("p99", 6) << pad("max", 6)
     << pad("max > K_cell", 14) << "cells > K_cell\n";
}

void print_stats_rows(std::ostream& os, const GeneratorStats& s) {
  const CellDensity& d = s.cell_density;
  const std::string over = d.max > 64 ? format("yes (%+.0f%%)", d.max_overflow_pct) : "no";
  os << pad(s.generator, 13) << pad("hexnav", 8) << pad(mean_std(s.obstacle_triangles), 16)
     << pad(mean_std(s.free_triangles), 16) << pad(mean_std(s.obstacle_polygons), 13)
     << pad(std::to_string(d.p50), 6) << pad(std::to_string(d.p90), 6) << pad(std::to_string(d.p95), 6)
     << pad(std::to_string(d.p99), 6) << pad(std::to_string(d.max), 6) << pad(over, 14)
     << format("%.2f%%", 100.0 * d.over_k_share) << "\n";
  if (const PaperRow* p = paper_row(s.generator)) {
    const std::string paper_over = p->max > 64 ? format("yes (%+.0f%%)", 100.0 * (p->max - 64) / 64.0) : "no";
    os << pad("", 13) << pad("paper", 8) << pad(mean_std(p->obstacle_triangles), 16)
       << pad(mean_std(p->free_triangles), 16) << pad(mean_std(p->obstacle_polygons), 13)
       << pad(std::to_string(p->p50), 6) << pad(std::to_string(p->p90), 6) << pad(std::to_string(p->p95), 6)
       << pad(std::to_string(p->p99), 6) << pad(std::to_string(p->max), 6) << pad(paper_over, 14) << "-\n";
  }
}

int run_stats(const StatsOptions& o) {
  const Budget budget = parse_budget(o.budget);
  std::vector<std::string> generators;
  if (o.generator == "all") {
    generators = generator_names();
  } else {
    generators.push_back(o.generator);
  }
  if (!o.json) print_stats_header(std::cout, o);
  std::string json = generators.size() > 1 ? "[" : "";
  for (std::size_t i = 0; i < generators.size(); ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const GeneratorStats s = compute_generator_stats(generators[i], o.count, budget);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::cerr << "hexnav maps stats: " << generators[i] << ": " << o.count << " maps in "
              << format("%.2f", seconds) << " s\n";
    if (o.json) {
      if (i) json += ",\n ";
      json += generator_stats_to_json(s);
    } else {
      print_stats_rows(std::cout, s);
      std::cout.flush();
    }
  }
  if (o.json) std::cout << json << (generators.size() > 1 ? "]\n" : "\n");
  return kExitOk;
}

// ------------------------------------------------------------ render

struct RenderOptions {
  std::string file;
  std::string generator;
  uint64_t seed = 0;
  std::string budget = "complex";
  bool sheet = false;
  std::string output;
  int size = 0;  // 0: 800 for one map, 400 per tile of a sheet
  bool free_edges = false;
};

// 4 tiles and 5 gaps of 8 pixels within an image's 16384 pixels a side.
constexpr int kMaxSheetTile = (16384 - 5 * 8) / 4;

Image contact_sheet(const RenderOptions& o) {
  const Budget budget = parse_budget(o.budget);
  const int tile = o.size > 0 ? o.size : 400;
  const int cols = 4, rows = 2, gap = 8;
  const int label_scale = tile >= 300 ? 2 : 1;
  const int label_h = text_height("Ag", label_scale) + 10;
  const int title_scale = label_scale + 1;
  const int title_h = text_height("Ag", title_scale) + 16;
  const int width = cols * tile + (cols + 1) * gap;
  const int height = title_h + rows * (label_h + tile) + (rows + 1) * gap;
  Image sheet(width, height, {255, 255, 255});
  const Rgb ink{20, 24, 32}, grey{90, 96, 108};
  draw_text(sheet, gap, 8,
            "hexnav map generators: seed " + std::to_string(o.seed) + ", budget " + budget_name(budget),
            ink, title_scale);
  const std::vector<std::string>& names = generator_names();
  MapImageStyle style;
  style.size_px = tile;
  style.free_edges = o.free_edges;
  for (std::size_t i = 0; i < names.size() && i < std::size_t(cols * rows); ++i) {
    const Map map = generate_map(names[i], o.seed, budget);
    const int x = gap + int(i % cols) * (tile + gap);
    const int y = title_h + gap + int(i / cols) * (label_h + tile + gap);
    draw_text(sheet, x, y + 2, names[i], ink, label_scale);
    const std::string counts = std::to_string(map.geometry.obstacles.size()) + " poly, " +
                               std::to_string(map.geometry.obstacle_triangles.size()) + " obst / " +
                               std::to_string(map.geometry.free_triangles.size()) + " free tris";
    const int cw = text_width(counts, 1);
    draw_text(sheet, x + tile - cw, y + label_h - text_height(counts, 1) - 4, counts, grey, 1);
    blit(sheet, render_map_image(map, style), x, y + label_h);
  }
  return sheet;
}

int run_render(const RenderOptions& o) {
  if (!o.file.empty()) check_output_not_input(o.output, {o.file});
  Image image;
  std::string what;
  if (o.sheet) {
    image = contact_sheet(o);
    what = "contact sheet of " + std::to_string(generator_names().size()) + " generators";
  } else {
    MapImageStyle style;
    style.size_px = o.size > 0 ? o.size : 800;
    style.free_edges = o.free_edges;
    const Map map = o.file.empty() ? generate_map(o.generator, o.seed, parse_budget(o.budget)) : load_map(o.file);
    image = render_map_image(map, style);
    what = (o.file.empty() ? o.generator + " seed " + std::to_string(o.seed) : o.file) + ": " + summary(map);
  }
  write_png(image, o.output);
  std::cout << o.output << ": " << image.width() << " x " << image.height() << " PNG, " << what << "\n";
  return kExitOk;
}

}  // namespace

void add_maps_command(CLI::App& app, Action* action) {
  CLI::App* maps = app.add_subcommand("maps", "Generate, validate, triangulate, measure and draw maps");
  maps->require_subcommand(1);

  {
    auto o = std::make_shared<GenerateOptions>();
    CLI::App* cmd = maps->add_subcommand("generate", "Generate a map of one family and save it as hexnav-map/1 JSON");
    cmd->add_option("--generator,-g", o->generator, "Map family")->required()->check(generator_validator(false));
    cmd->add_option("--seed,-s", o->seed, "Map seed (unsigned 64-bit)")->required()->check(seed_validator());
    cmd->add_option("--budget,-b", o->budget, "Primitive budget: simple (6x10), complex (64x256) or PxT")
        ->check(budget_validator())
        ->capture_default_str();
    cmd->add_option("--output,-o", o->output, "Output map file (written atomically)")->required();
    cmd->callback([o, action] { *action = [o] { return run_generate(*o); }; });
  }
  {
    auto file = std::make_shared<std::string>();
    CLI::App* cmd = maps->add_subcommand(
        "validate", "Load and check a map file (hexnav-map/1 or GeoJSON); exit 0 with a summary, 1 with the problem");
    cmd->add_option("file", *file, "Map file")->required();
    cmd->callback([file, action] { *action = [file] { return run_validate(*file); }; });
  }
  {
    auto file = std::make_shared<std::string>();
    CLI::App* cmd = maps->add_subcommand(
        "triangulate",
        "Print a map's obstacle and free-space triangles as JSON, in the simulator's order and vertex order");
    cmd->add_option("file", *file, "Map file")->required();
    cmd->callback([file, action] { *action = [file] { return run_triangulate(*file); }; });
  }
  {
    auto o = std::make_shared<StatsOptions>();
    CLI::App* cmd = maps->add_subcommand(
        "stats", "Geometry counts and per-cell density over seeds 0..N-1, beside the paper's Table 3");
    cmd->add_option("--generator,-g", o->generator, "Map family, or all")->required()->check(generator_validator(true));
    cmd->add_option("--count,-n", o->count, "Maps per generator (seeds 0..count-1)")
        ->check(CLI::Range(1, 1000000))
        ->capture_default_str();
    cmd->add_option("--budget,-b", o->budget, "Primitive budget: simple (6x10), complex (64x256) or PxT")
        ->check(budget_validator())
        ->capture_default_str();
    cmd->add_flag("--json", o->json, "Print JSON (an array with --generator all) instead of the table");
    cmd->callback([o, action] { *action = [o] { return run_stats(*o); }; });
  }
  {
    auto o = std::make_shared<RenderOptions>();
    CLI::App* cmd = maps->add_subcommand(
        "render", "Draw a map (a file, or a generated one) or a contact sheet of all families as PNG");
    CLI::Option* file = cmd->add_option("file", o->file, "Map file to draw");
    CLI::Option* gen = cmd->add_option("--generator,-g", o->generator, "Draw a generated map of this family")
                           ->check(generator_validator(false));
    CLI::Option* seed = cmd->add_option("--seed,-s", o->seed, "Seed of the generated map(s)")
                           ->check(seed_validator())
                           ->capture_default_str();
    CLI::Option* budget = cmd->add_option("--budget,-b", o->budget, "Budget of the generated map(s)")
                              ->check(budget_validator())
                              ->capture_default_str();
    CLI::Option* sheet = cmd->add_flag("--sheet", o->sheet, "A labelled 4 x 2 contact sheet of all eight families");
    cmd->add_option("--output,-o", o->output, "Output PNG (written atomically)")->required();
    cmd->add_option("--size", o->size,
                    "Side of the image in pixels, 16 to 8192 (default 800), or of each sheet tile, 16 to " +
                        std::to_string(kMaxSheetTile) + " (default 400)")
        ->check(CLI::Range(16, 8192));
    cmd->add_flag("--free-edges", o->free_edges, "Also draw the free-space triangulation, faintly");
    file->excludes(gen);
    file->excludes(sheet);
    gen->excludes(sheet);
    file->excludes(seed);
    file->excludes(budget);
    cmd->callback([o, action] {
      if (!o->sheet && o->file.empty() && o->generator.empty()) {
        throw CLI::ValidationError("render", "give a map FILE, --generator G or --sheet");
      }
      if (o->sheet && o->size > kMaxSheetTile) {
        throw CLI::ValidationError("--size", "--size " + std::to_string(o->size) + " with --sheet: a sheet tile is at most " +
                                                 std::to_string(kMaxSheetTile) +
                                                 " pixels (4 tiles and 5 gaps of 8 fit a 16384-pixel-wide image)");
      }
      *action = [o] { return run_render(*o); };
    });
  }
}

}  // namespace hexnav::cli
