#include "rollout_command.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "core/hex.h"
#include "env/batch_env.h"
#include "env/random_policy.h"
#include "env/step_logic.h"
#include "cli_common.h"
#include "inspect_common.h"
#include "maps/generators.h"
#include "maps/map_io.h"
#include "maps/prepared.h"
#include "obs/cpu_obs.h"
#include "obs/obs_layout.h"
#include "render/map_image.h"
#include "render/raster_image.h"

namespace hexnav::cli {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct RolloutOptions {
  std::string map_file;
  std::string generator;
  uint64_t seed = 0;
  std::string budget = "complex";
  std::string policy;
  int steps = 256;
  uint64_t seed_env = 0;
  float difficulty = -1.0f;  // < 0: the curriculum draws it
  HexConfig hex;
  int size = 800;
  std::string output;
};

// One episode and the first HEX observation of it.
struct Episode {
  Vec2 start, goal;
  std::vector<Vec2> path;  // positions, start first, the final position last
  int steps = 0;
  std::string outcome;     // success, collision or truncation
  Vec2 rejected;           // collision: the proposal that was blocked
  std::vector<uint8_t> cell_mask;  // [M] of the first observation
  KeptTriangles kept;              // of the first observation
};

template <class T>
const T* buffer_data(BatchEnv& env, const std::string& name) {
  return static_cast<const T*>(env.buffer(name).data);
}

Episode run_episode(const RolloutOptions& o, const std::shared_ptr<const Map>& map) {
  EnvConfig c;
  c.num_envs = 1;
  c.num_threads = 1;
  c.backend = Backend::cpu;
  c.seed = o.seed_env;
  c.obs = ObsKind::hex;
  c.hex = o.hex;
  c.task.t_max = o.steps;
  c.reset.fixed_difficulty = o.difficulty;
  c.maps = {map};
  const std::unique_ptr<BatchEnv> env = make_batch_env(c);

  Episode ep;
  ep.start = buffer_data<Vec2>(*env, "state/position")[0];
  ep.goal = buffer_data<Vec2>(*env, "state/goal")[0];
  ep.path.push_back(ep.start);
  {
    // the first observation again, on the CPU builders, asking which triangles they kept
    const PreparedMap prepared = prepare_map(*map);
    const ObsSettings settings = obs_settings_of(c);
    std::vector<BufferView> buffers = observation_layout(settings, 1);
    std::vector<std::vector<uint8_t>> storage(buffers.size());
    for (std::size_t i = 0; i < buffers.size(); ++i) {
      storage[i].resize(std::size_t(buffers[i].bytes()));
      buffers[i].data = storage[i].data();
    }
    const ObservationOutputs out = bind_observation_outputs(settings, buffers);
    ObsScratch scratch;
    build_observation(settings, out, 0, view_of(prepared), nullptr, ep.start, ep.goal, scratch, &ep.kept);
    ep.cell_mask.assign(out.hex.cell_mask, out.hex.cell_mask + o.hex.M);
  }
  for (int t = 0; t < o.steps; ++t) {
    const Vec2 a = o.policy == "random" ? random_action(o.seed_env, 0, uint32_t(t)) : straight_action();
    const Vec2 x = ep.path.back();
    const float action[2] = {a.x, a.y};
    env->step(action);
    ep.steps = t + 1;
    const Outcome outcome = Outcome(buffer_data<uint8_t>(*env, "outcome")[0]);
    if (is_finished(outcome)) {
      ep.path.push_back(buffer_data<Vec2>(*env, "final/position")[0]);
      if (outcome == Outcome::success) {
        ep.outcome = "success";
      } else if (outcome == Outcome::collision) {
        ep.outcome = "collision";
        ep.rejected = proposed_move(x, ep.goal, a, c.task.alpha);  // the move the step refused
      } else {
        ep.outcome = "truncation";
      }
      return ep;
    }
    ep.path.push_back(buffer_data<Vec2>(*env, "state/position")[0]);
  }
  ep.outcome = "truncation";  // not reached: t_max = steps truncates the last step
  return ep;
}

Image upscale(const Image& image, int factor) {
  Image out(image.width() * factor, image.height() * factor);
  for (int y = 0; y < out.height(); ++y) {
    for (int x = 0; x < out.width(); ++x) out.set(x, y, image.at(x / factor, y / factor));
  }
  return out;
}

const Rgb kInk{20, 24, 32};
const Rgb kPath{28, 98, 214};
const Rgb kStart{34, 150, 64};
const Rgb kGoal{206, 38, 38};
const Rgb kKept{242, 158, 52};
const Rgb kKeptEdge{168, 92, 18};
const Rgb kCell{150, 128, 196};
const Rgb kOccupiedCell{104, 52, 168};

// The map (render_map_image) with the episode over it: the hex cells and
// kept triangles of the first observation, the path, start, goal (with its
// epsilon circle) and, after a collision, the blocked move; a caption below.
Image rollout_image(const Map& map, const Episode& ep, const RolloutOptions& o, const std::string& title) {
  const int k = 3;  // supersampling of the overlay, as render_map_image's default
  MapImageStyle style;
  style.size_px = o.size;
  style.supersample = k;
  // The map is drawn at its final size and blown up k times, so downsampling
  // gives its own pixels back; the overlay is drawn at k times the size and
  // antialiased by that downsampling.
  Image canvas = upscale(render_map_image(map, style), k);
  // render_map_image's world-to-pixel map at k times the size
  const double margin = std::max(4.0, std::round(o.size * 0.02)) * k;
  const double scale = o.size * k - 2 * margin;
  auto px = [&](Vec2d p) { return Vec2d{margin + p.x * scale, margin + (1.0 - p.y) * scale}; };
  auto pf = [&](Vec2 p) { return px(to_double(p)); };
  const double unit = std::max(1.0, o.size / 800.0) * k;  // one final pixel at 800 px

  const EgoFrame frame = ego_frame_of(ep.start, ep.goal);
  auto world_of_ego = [&](Vec2d e) {
    return Vec2d{frame.origin.x + frame.cos_theta * e.x - frame.sin_theta * e.y,
                 frame.origin.y + frame.sin_theta * e.x + frame.cos_theta * e.y};
  };

  // kept triangles of the first observation
  for (int32_t t : ep.kept.triangle) {
    if (t < 0) continue;
    const Triangle& tri = map.geometry.obstacle_triangles[std::size_t(t)];
    fill_triangle(canvas, pf(tri.a), pf(tri.b), pf(tri.c), kKept);
  }
  for (int32_t t : ep.kept.triangle) {
    if (t < 0) continue;
    const Triangle& tri = map.geometry.obstacle_triangles[std::size_t(t)];
    draw_line(canvas, pf(tri.a), pf(tri.b), kKeptEdge, 0.8 * unit);
    draw_line(canvas, pf(tri.b), pf(tri.c), kKeptEdge, 0.8 * unit);
    draw_line(canvas, pf(tri.c), pf(tri.a), kKeptEdge, 0.8 * unit);
  }
  // hex cells of the ring (pointy-top, circumradius s), occupied kept cells stronger
  const double s = o.hex.s, half_w = 0.5 * std::sqrt(3.0) * s;
  const Vec2d corner[6] = {{0, s}, {half_w, 0.5 * s}, {half_w, -0.5 * s}, {0, -s}, {-half_w, -0.5 * s}, {-half_w, 0.5 * s}};
  auto draw_cell = [&](Axial h, Rgb color, double width) {
    const Vec2 c = hex_center(h, o.hex.s);
    for (int i = 0; i < 6; ++i) {
      const Vec2d a = world_of_ego({c.x + corner[i].x, c.y + corner[i].y});
      const Vec2d b = world_of_ego({c.x + corner[(i + 1) % 6].x, c.y + corner[(i + 1) % 6].y});
      draw_line(canvas, px(a), px(b), color, width);
    }
  };
  for (int32_t i = 0; i < hex_cell_count(o.hex.R); ++i) draw_cell(hex_cell_at(i, o.hex.R), kCell, 0.8 * unit);
  for (std::size_t row = 0; row < ep.cell_mask.size(); ++row) {
    if (ep.cell_mask[row]) draw_cell(ep.kept.cell[row], kOccupiedCell, 1.6 * unit);
  }
  // the path
  for (std::size_t i = 1; i < ep.path.size(); ++i) draw_line(canvas, pf(ep.path[i - 1]), pf(ep.path[i]), kPath, 2.0 * unit);
  auto disc = [&](Vec2d centre, double radius, Rgb color) {
    const int n = 32;
    for (int i = 0; i < n; ++i) {
      const double a0 = 2 * kPi * i / n, a1 = 2 * kPi * (i + 1) / n;
      fill_triangle(canvas, centre, {centre.x + radius * std::cos(a0), centre.y + radius * std::sin(a0)},
                    {centre.x + radius * std::cos(a1), centre.y + radius * std::sin(a1)}, color);
    }
  };
  auto circle = [&](Vec2d centre, double radius, Rgb color, double width) {
    const int n = 64;
    for (int i = 0; i < n; ++i) {
      const double a0 = 2 * kPi * i / n, a1 = 2 * kPi * (i + 1) / n;
      draw_line(canvas, {centre.x + radius * std::cos(a0), centre.y + radius * std::sin(a0)},
                {centre.x + radius * std::cos(a1), centre.y + radius * std::sin(a1)}, color, width);
    }
  };
  circle(pf(ep.goal), TaskConfig{}.epsilon * scale, kGoal, 1.2 * unit);
  disc(pf(ep.goal), 4.5 * unit, kGoal);
  disc(pf(ep.start), 4.5 * unit, kStart);
  if (ep.outcome == "collision") {
    const Vec2d at = pf(ep.path.back()), to = pf(ep.rejected);
    draw_line(canvas, at, to, kGoal, 1.5 * unit);
    const double r = 4.0 * unit;
    draw_line(canvas, {to.x - r, to.y - r}, {to.x + r, to.y + r}, kGoal, 1.5 * unit);
    draw_line(canvas, {to.x - r, to.y + r}, {to.x + r, to.y - r}, kGoal, 1.5 * unit);
  }
  const Image picture = downsample(canvas, k);

  // caption: what ran, then a legend in the colours used
  const int text_scale = o.size >= 600 ? 2 : 1;
  const int line_h = text_height("Ag", text_scale) + 6;
  Image out(picture.width(), picture.height() + 2 * line_h + 8, {255, 255, 255});
  blit(out, picture, 0, 0);
  const int x0 = std::max(4, int(std::round(o.size * 0.02)));
  draw_text(out, x0, picture.height() + 2, title, kInk, text_scale);
  int x = x0;
  const struct {
    std::string text;
    Rgb color;
  } legend[] = {{"start", kStart},
                {"goal", kGoal},
                {"path", kPath},
                {"kept HEX triangles", kKeptEdge},
                {"HEX cells (R " + std::to_string(o.hex.R) + ", s " + label_number(o.hex.s) + ")", kOccupiedCell}};
  for (const auto& item : legend) {
    draw_text(out, x, picture.height() + 2 + line_h, item.text, item.color, text_scale);
    x += text_width(item.text, text_scale) + 4 * text_scale * 3;
  }
  return out;
}

int run_rollout(const RolloutOptions& o) {
  if (!o.map_file.empty()) check_output_not_input(o.output, {o.map_file});
  std::shared_ptr<const Map> map;
  std::string what;
  if (!o.map_file.empty()) {
    map = std::make_shared<const Map>(load_map(o.map_file));
    what = o.map_file;
  } else {
    map = std::make_shared<const Map>(generate_map(o.generator, o.seed, parse_budget(o.budget)));
    what = o.generator + " seed " + std::to_string(o.seed) + " (" + o.budget + ")";
  }
  const Episode ep = run_episode(o, map);
  const std::string result = std::to_string(ep.steps) + (ep.steps == 1 ? " step, " : " steps, ") + ep.outcome;
  const Image image = rollout_image(*map, ep, o, "policy " + o.policy + ", seed-env " + std::to_string(o.seed_env) +
                                                     ": " + result);
  write_png(image, o.output);
  std::cout << o.output << ": " << what << ", policy " << o.policy << ": steps " << ep.steps << ", outcome "
            << ep.outcome << ", final position " << point_text(ep.path.back()) << " (start " << point_text(ep.start)
            << ", goal " << point_text(ep.goal) << ")\n";
  return kExitOk;
}

}  // namespace

void add_rollout_command(CLI::App& app, Action* action) {
  auto o = std::make_shared<RolloutOptions>();
  CLI::App* cmd = app.add_subcommand(
      "rollout",
      "Run one episode with a scripted policy (CPU, one environment) and draw it over the map as PNG");
  CLI::Option* file = cmd->add_option("--map", o->map_file, "Map file (hexnav-map/1 or GeoJSON)");
  CLI::Option* gen = cmd->add_option("--generator,-g", o->generator, "Use a generated map of this family")
                         ->check(generator_validator(false));
  // no -s here: --s is the HEX cell size
  CLI::Option* seed = cmd->add_option("--seed", o->seed, "Seed of the generated map")->check(seed_validator());
  CLI::Option* budget = cmd->add_option("--budget,-b", o->budget, "Budget of the generated map")
                            ->check(budget_validator())
                            ->capture_default_str();
  cmd->add_option("--policy", o->policy, "Scripted policy: uniform random actions, or straight toward the goal")
      ->required()
      ->check(CLI::IsMember({"random", "straight"}));
  add_setting_option(cmd, "t_max", &o->steps, "--steps")->check(CLI::Range(1, 1000000));
  add_setting_option(cmd, "seed", &o->seed_env, "--seed-env");
  add_setting_option(cmd, "fixed_difficulty", &o->difficulty, "--difficulty")
      ->check(CLI::Validator(
          [](std::string& text) -> std::string {
            double v = 0;
            if (!parse_double(text, &v) || !std::isfinite(v)) return "\"" + text + "\" is not a finite number";
            if (!(v >= 0.0 && v <= 1.0)) return "\"" + text + "\" is outside [0, 1]";
            return "";
          },
          "FLOAT in [0, 1]"));
  add_hex_options(cmd, &o->hex);
  cmd->add_option("--size", o->size, "Side of the map picture in pixels")
      ->check(CLI::Range(16, 4096))
      ->capture_default_str();
  cmd->add_option("--output,-o", o->output, "Output PNG (written atomically)")->required();
  file->excludes(gen);
  file->excludes(seed);
  file->excludes(budget);
  gen->needs(seed);
  seed->needs(gen);
  budget->needs(gen);
  cmd->callback([o, action] {
    if (o->map_file.empty() && o->generator.empty()) {
      throw CLI::ValidationError("rollout", "give --map FILE or --generator G --seed N");
    }
    check_hex_slots(o->hex);
    *action = [o] { return run_rollout(*o); };
  });
}

}  // namespace hexnav::cli
