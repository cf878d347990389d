#include "eval/protocol.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "maps/generators.h"
#include "render/map_image.h"
#include "render/raster_image.h"

namespace hexnav::eval {
namespace fs = std::filesystem;
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// A split's maps for one budget, shared by every entry evaluated on them,
// with their oracle planners and, per difficulty, the tasks and oracle
// lengths of the last batch (the same seed gives every policy the same
// tasks, so the oracle runs once per task).
struct MapSet {
  std::vector<MapKey> keys;
  std::vector<std::shared_ptr<const Map>> maps;
  std::unique_ptr<OracleCache> planners = std::make_unique<OracleCache>(1);
  struct Scored {
    std::vector<Episode> tasks;  // map, start and goal only
    std::vector<double> oracle;
  };
  std::map<float, Scored> scored;
};

bool same_tasks(const std::vector<Episode>& a, const std::vector<Episode>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i].map != b[i].map || !(a[i].start == b[i].start) || !(a[i].goal == b[i].goal)) return false;
  }
  return true;
}

std::string map_cache_key(const std::string& budget, const MapKey& k) {
  return budget + "|" + k.generator + "|" + std::to_string(k.seed);
}

void check_settings(const std::vector<PolicyEntry>& entries, const ProtocolSettings& s) {
  if (entries.empty()) throw Error("evaluation: no policy to evaluate");
  if (s.splits.empty()) throw Error("evaluation: no split");
  if (s.difficulties.empty()) throw Error("evaluation: no difficulty");
  for (float t : s.difficulties) {
    if (!(t >= 0.0f && t <= 1.0f)) throw Error("evaluation: difficulty " + std::to_string(t) + " is outside [0, 1]");
  }
  if (s.episodes < 1) throw Error("evaluation: episodes = " + std::to_string(s.episodes) + " must be >= 1");
  if (s.maps < 1) throw Error("evaluation: maps = " + std::to_string(s.maps) + " must be >= 1");
  if (s.draw < 0 || s.draw > s.episodes) {
    throw Error("evaluation: draw = " + std::to_string(s.draw) + " must lie in [0, episodes = " +
                std::to_string(s.episodes) + "]");
  }
  std::map<std::string, bool> kind;
  for (const PolicyEntry& e : entries) {
    if (e.label.empty()) throw Error("evaluation: a policy without a label");
    if (!e.make) throw Error("evaluation: policy " + e.label + " has no constructor");
    const auto it = kind.find(e.label);
    if (it != kind.end() && it->second != e.reference) {
      throw Error("evaluation: label " + e.label + " names both a reference and a learned policy");
    }
    kind[e.label] = e.reference;
  }
}

}  // namespace

Metrics summarize(const std::vector<Episode>& episodes, const std::vector<double>& oracle,
                  const std::vector<int32_t>& which) {
  Metrics m;
  double efficiency_sum = 0, length_sum = 0;
  for (int32_t i : which) {
    const Episode& ep = episodes[size_t(i)];
    ++m.episodes;
    length_sum += ep.length;
    if (!std::isfinite(oracle[size_t(i)])) ++m.unreachable;
    switch (ep.outcome) {
      case Outcome::success:
        ++m.successes;
        efficiency_sum += path_efficiency(oracle[size_t(i)], ep.path_length);
        break;
      case Outcome::collision: ++m.collisions; break;
      case Outcome::timeout: ++m.timeouts; break;
      case Outcome::running: throw Error("summarize: episode " + std::to_string(i) + " has not finished");
    }
  }
  if (m.episodes == 0) {
    m.success_rate = m.episode_length = m.collision_rate = m.timeout_rate = m.efficiency = kNaN;
    return m;
  }
  const double n = double(m.episodes);
  m.success_rate = double(m.successes) / n;
  m.collision_rate = double(m.collisions) / n;
  m.timeout_rate = double(m.timeouts) / n;
  m.episode_length = length_sum / n;
  m.efficiency = m.successes ? efficiency_sum / double(m.successes) : kNaN;
  return m;
}

EvalReport evaluate(const std::vector<PolicyEntry>& entries, const ProtocolSettings& s) {
  check_settings(entries, s);
  const double t0 = now_seconds();
  EvalReport report;
  report.settings = s;
  for (const PolicyEntry& e : entries) {
    report.entries.push_back(e);
    report.entries.back().make = nullptr;
  }
  std::map<std::string, std::shared_ptr<const Map>> map_cache;
  std::map<std::string, MapSet> sets;

  for (size_t ei = 0; ei < entries.size(); ++ei) {
    const PolicyEntry& entry = entries[ei];
    const std::unique_ptr<Policy> policy = entry.make();
    const Budget budget = parse_budget(entry.run.budget);
    const std::string budget_text = budget_name(budget);
    for (Split split : s.splits) {
      const std::vector<MapKey> keys = split_map_keys(entry.run, split, s.maps);
      std::string set_key = budget_text;
      for (const MapKey& k : keys) set_key += "," + k.generator + ":" + std::to_string(k.seed);
      MapSet& set = sets[set_key];
      if (set.maps.empty()) {
        std::vector<MapKey> missing;
        for (const MapKey& k : keys) {
          if (!map_cache.count(map_cache_key(budget_text, k))) missing.push_back(k);
        }
        const std::vector<std::shared_ptr<const Map>> made = generate_split_maps(missing, budget, s.threads);
        for (size_t i = 0; i < missing.size(); ++i) map_cache[map_cache_key(budget_text, missing[i])] = made[i];
        set.keys = keys;
        for (const MapKey& k : keys) set.maps.push_back(map_cache.at(map_cache_key(budget_text, k)));
      }
      // families in order of first appearance
      std::vector<std::string> families;
      for (const MapKey& k : keys) {
        if (std::find(families.begin(), families.end(), k.generator) == families.end()) families.push_back(k.generator);
      }
      for (float t : s.difficulties) {
        EpisodeSettings es;
        es.episodes = s.episodes;
        es.seed = s.seed;
        es.difficulty = t;
        es.backend = s.backend;
        es.threads = s.threads;
        es.task.t_max = entry.run.t_max;
        es.no_sight_probability = entry.run.no_sight_probability;
        es.goal_in_start_component = s.goal_in_start_component;
        es.record_paths = s.draw;
        std::vector<Episode> episodes;
        try {
          episodes = run_episodes(set.maps, es, *policy);
        } catch (const Error& e) {
          throw Error("evaluating " + entry.label + (entry.run.dir.empty() ? "" : " (run " + entry.run.dir + ")") +
                      " on " + split_name(split) + " at difficulty " + std::to_string(t) + ": " + e.what());
        }
        MapSet::Scored& scored = set.scored[t];
        if (!same_tasks(scored.tasks, episodes)) {
          scored.oracle = oracle_lengths(set.maps, episodes, es.task.epsilon, *set.planners, s.threads);
          scored.tasks = episodes;
          for (Episode& task : scored.tasks) task.path.clear();
        }
        std::vector<int32_t> all(episodes.size());
        for (size_t i = 0; i < all.size(); ++i) all[i] = int32_t(i);
        const Metrics overall = summarize(episodes, scored.oracle, all);
        report.rows.push_back({ei, split, t, "all", overall});
        for (const std::string& f : families) {
          std::vector<int32_t> which;
          for (int32_t i : all) {
            if (set.keys[size_t(episodes[size_t(i)].map)].generator == f) which.push_back(i);
          }
          report.rows.push_back({ei, split, t, f, summarize(episodes, scored.oracle, which)});
        }
        if (s.draw > 0) {
          DrawnEpisodes d;
          d.entry = ei;
          d.split = split;
          d.difficulty = t;
          d.episodes.assign(episodes.begin(), episodes.begin() + s.draw);
          d.oracle.assign(scored.oracle.begin(), scored.oracle.begin() + s.draw);
          d.maps = set.maps;
          d.keys = set.keys;
          report.drawn.push_back(std::move(d));
        }
        if (s.progress) {
          std::fprintf(stderr, "eval: %s%s %s t=%.2f: success %.3f, efficiency %.3f, collisions %.3f (%.0f s)\n",
                       entry.label.c_str(), entry.run.dir.empty() ? "" : (" [" + entry.run.dir + "]").c_str(),
                       split_name(split).c_str(), double(t), overall.success_rate, overall.efficiency,
                       overall.collision_rate, now_seconds() - t0);
        }
      }
    }
  }
  report.seconds = now_seconds() - t0;
  return report;
}

namespace {

nlohmann::json number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

// Mean and sample standard deviation (0 for one value) of the finite values.
nlohmann::json spread(const std::vector<double>& values) {
  std::vector<double> v;
  for (double x : values) {
    if (std::isfinite(x)) v.push_back(x);
  }
  nlohmann::json j;
  j["n"] = v.size();
  if (v.empty()) {
    j["mean"] = nullptr;
    j["std"] = nullptr;
    return j;
  }
  double mean = 0;
  for (double x : v) mean += x;
  mean /= double(v.size());
  double ss = 0;
  for (double x : v) ss += (x - mean) * (x - mean);
  j["mean"] = mean;
  j["std"] = v.size() > 1 ? std::sqrt(ss / double(v.size() - 1)) : 0.0;
  return j;
}

const char* kMetricNames[] = {"success_rate", "efficiency", "episode_length", "collision_rate", "timeout_rate",
                              "unreachable"};

double metric_value(const Metrics& m, int k) {
  switch (k) {
    case 0: return m.success_rate;
    case 1: return m.efficiency;
    case 2: return m.episode_length;
    case 3: return m.collision_rate;
    case 4: return m.timeout_rate;
    default: return double(m.unreachable);
  }
}

nlohmann::json metrics_json(const Metrics& m) {
  nlohmann::json j;
  j["episodes"] = m.episodes;
  j["successes"] = m.successes;
  j["collisions"] = m.collisions;
  j["timeouts"] = m.timeouts;
  for (int k = 0; k < 6; ++k) j[kMetricNames[k]] = number(metric_value(m, k));
  j["unreachable"] = m.unreachable;
  return j;
}

std::vector<std::string> labels_in_order(const EvalReport& r) {
  std::vector<std::string> labels;
  for (const PolicyEntry& e : r.entries) {
    if (std::find(labels.begin(), labels.end(), e.label) == labels.end()) labels.push_back(e.label);
  }
  return labels;
}

}  // namespace

std::string report_json(const EvalReport& r) {
  nlohmann::json j;
  j["format"] = "hexnav-eval/1";
  nlohmann::json st;
  for (Split sp : r.settings.splits) st["splits"].push_back(split_name(sp));
  for (float t : r.settings.difficulties) st["difficulties"].push_back(double(t));
  st["episodes"] = r.settings.episodes;
  st["maps"] = r.settings.maps;
  st["seed"] = r.settings.seed;
  st["device"] = r.settings.backend == Backend::cuda ? "cuda" : "cpu";
  st["goal_in_start_component"] = r.settings.goal_in_start_component;
  st["action"] = "the policy's mean action (tanh of the Gaussian mean); references: straight (1, 0), random";
  j["settings"] = st;
  j["seconds"] = r.seconds;
  for (const PolicyEntry& e : r.entries) {
    nlohmann::json ej;
    ej["label"] = e.label;
    ej["reference"] = e.reference;
    ej["run"] = e.run.dir;
    ej["encoder"] = e.reference ? "" : e.run.encoder;
    ej["size"] = e.run.size;
    ej["training_seed"] = e.run.seed;
    ej["regime"] = e.run.regime;
    ej["generators"] = e.run.generators;
    ej["ood_generators"] = ood_generators(e.run);
    ej["budget"] = e.run.budget;
    ej["t_max"] = e.run.t_max;
    ej["checkpoint"] = e.checkpoint;
    if (e.M > 0) ej["M"] = e.M;
    if (e.K_cell > 0) ej["K_cell"] = e.K_cell;
    j["entries"].push_back(ej);
  }
  for (const ResultRow& row : r.rows) {
    nlohmann::json rj = metrics_json(row.metrics);
    rj["entry"] = row.entry;
    rj["label"] = r.entries[row.entry].label;
    rj["split"] = split_name(row.split);
    rj["difficulty"] = double(row.difficulty);
    rj["family"] = row.family;
    j["rows"].push_back(rj);
  }
  // per label, split, difficulty and family: mean and std over the label's runs
  const std::vector<std::string> labels = labels_in_order(r);
  for (const std::string& label : labels) {
    std::map<std::tuple<int, float, std::string>, std::vector<const ResultRow*>> groups;
    std::vector<std::tuple<int, float, std::string>> order;
    for (const ResultRow& row : r.rows) {
      if (r.entries[row.entry].label != label) continue;
      const auto key = std::make_tuple(int(row.split), row.difficulty, row.family);
      if (!groups.count(key)) order.push_back(key);
      groups[key].push_back(&row);
    }
    for (const auto& key : order) {
      nlohmann::json a;
      a["label"] = label;
      a["reference"] = r.entries[groups[key].front()->entry].reference;
      a["split"] = split_name(Split(std::get<0>(key)));
      a["difficulty"] = double(std::get<1>(key));
      a["family"] = std::get<2>(key);
      a["runs"] = groups[key].size();
      for (int k = 0; k < 6; ++k) {
        std::vector<double> v;
        for (const ResultRow* row : groups[key]) v.push_back(metric_value(row->metrics, k));
        a[kMetricNames[k]] = spread(v);
      }
      j["aggregate"].push_back(a);
    }
    // per split: each run's average over the difficulties (family "all"), then mean and std over runs
    for (Split sp : r.settings.splits) {
      std::map<size_t, std::vector<const ResultRow*>> by_entry;
      for (const ResultRow& row : r.rows) {
        if (r.entries[row.entry].label == label && row.split == sp && row.family == "all") {
          by_entry[row.entry].push_back(&row);
        }
      }
      if (by_entry.empty()) continue;
      nlohmann::json a;
      a["label"] = label;
      a["reference"] = r.entries[by_entry.begin()->first].reference;
      a["split"] = split_name(sp);
      a["runs"] = by_entry.size();
      for (int k = 0; k < 6; ++k) {
        std::vector<double> per_run;
        for (const auto& [entry, rows] : by_entry) {
          double sum = 0;
          int n = 0;
          for (const ResultRow* row : rows) {
            const double v = metric_value(row->metrics, k);
            if (std::isfinite(v)) {
              sum += v;
              ++n;
            }
          }
          per_run.push_back(n ? sum / n : kNaN);
        }
        a[kMetricNames[k]] = spread(per_run);
      }
      j["averages"].push_back(a);
    }
  }
  return j.dump(1) + "\n";
}

std::string report_csv(const EvalReport& r) {
  std::string out =
      "label,reference,run,training_seed,M,K_cell,split,difficulty,family,episodes,successes,success_rate,efficiency,"
      "episode_length,collision_rate,timeout_rate,unreachable\n";
  auto num = [](double v) {
    if (!std::isfinite(v)) return std::string();
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return std::string(buf);
  };
  auto quoted = [](const std::string& s) {
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
  };
  for (const ResultRow& row : r.rows) {
    const PolicyEntry& e = r.entries[row.entry];
    const Metrics& m = row.metrics;
    out += quoted(e.label) + "," + (e.reference ? "1" : "0") + "," + quoted(e.run.dir) + "," +
           std::to_string(e.run.seed) + "," + (e.M > 0 ? std::to_string(e.M) : "") + "," +
           (e.K_cell > 0 ? std::to_string(e.K_cell) : "") + "," + split_name(row.split) + "," +
           num(row.difficulty) + "," + row.family + "," + std::to_string(m.episodes) + "," +
           std::to_string(m.successes) + "," + num(m.success_rate) + "," + num(m.efficiency) + "," +
           num(m.episode_length) + "," + num(m.collision_rate) + "," + num(m.timeout_rate) + "," +
           std::to_string(m.unreachable) + "\n";
  }
  return out;
}

namespace {

constexpr double kPi = 3.14159265358979323846;

// render_map_image's world-to-pixel map: D fills the image but for a margin, y up.
struct TileFrame {
  double margin, scale;
  Vec2d px(Vec2d p) const { return {margin + p.x * scale, margin + (1.0 - p.y) * scale}; }
};

void draw_circle(Image& image, Vec2d c, double radius, Rgb color, double width) {
  const int n = 40;
  for (int i = 0; i < n; ++i) {
    const double a0 = 2 * kPi * i / n, a1 = 2 * kPi * (i + 1) / n;
    draw_line(image, {c.x + radius * std::cos(a0), c.y + radius * std::sin(a0)},
              {c.x + radius * std::cos(a1), c.y + radius * std::sin(a1)}, color, width);
  }
}

std::string file_safe(const std::string& s) {
  std::string out;
  for (char c : s) out += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_') ? c : '_';
  return out;
}

}  // namespace

std::vector<std::string> draw_contact_sheets(const EvalReport& r, const std::string& dir, int32_t tile_px) {
  std::vector<std::string> written;
  if (r.drawn.empty()) return written;
  const int tile = std::max(64, tile_px), gap = 6, label_h = 14, row_label_w = 56;
  const Rgb ink{30, 30, 30}, path_color{28, 98, 214}, oracle_color{240, 140, 20}, start_color{34, 150, 64},
      goal_color{206, 38, 38};
  for (const std::string& label : labels_in_order(r)) {
    // the label's first entry (one run) is drawn
    size_t entry = r.entries.size();
    for (size_t i = 0; i < r.entries.size(); ++i) {
      if (r.entries[i].label == label) {
        entry = i;
        break;
      }
    }
    for (Split split : r.settings.splits) {
      std::vector<const DrawnEpisodes*> rows;
      for (const DrawnEpisodes& d : r.drawn) {
        if (d.entry == entry && d.split == split) rows.push_back(&d);
      }
      if (rows.empty()) continue;
      const int cols = int(rows.front()->episodes.size());
      const int width = row_label_w + cols * (tile + gap) + gap;
      const int height = 28 + int(rows.size()) * (tile + label_h + gap) + gap;
      Image sheet(width, height, {255, 255, 255});
      draw_text(sheet, gap, 8,
                label + " on " + split_name(split) +
                    ": executed path (blue), oracle path (orange), start (green), goal disc (red)",
                ink, 1);
      for (size_t ri = 0; ri < rows.size(); ++ri) {
        const DrawnEpisodes& d = *rows[ri];
        const int y = 28 + int(ri) * (tile + label_h + gap);
        char t_text[32];
        std::snprintf(t_text, sizeof t_text, "t = %.2f", double(d.difficulty));
        draw_text(sheet, gap, y + label_h + tile / 2, t_text, ink, 1);
        for (int c = 0; c < cols; ++c) {
          const Episode& ep = d.episodes[size_t(c)];
          const Map& map = *d.maps[size_t(ep.map)];
          MapImageStyle style;
          style.size_px = tile;
          Image image = render_map_image(map, style);
          const double margin = std::max(4.0, std::round(tile * 0.02));
          const TileFrame f{margin, tile - 2 * margin};
          const double unit = std::max(1.0, tile / 300.0);
          if (std::isfinite(d.oracle[size_t(c)])) {
            OracleOptions options;
            options.goal_radius = 0.03;
            const OraclePlanner planner(map.geometry, {}, 1);
            const std::optional<OraclePath> p = planner.path(to_double(ep.start), to_double(ep.goal), options);
            if (p) {
              for (size_t k = 1; k < p->points.size(); ++k) {
                draw_line(image, f.px(p->points[k - 1]), f.px(p->points[k]), oracle_color, 1.5 * unit);
              }
            }
          }
          for (size_t k = 1; k < ep.path.size(); ++k) {
            draw_line(image, f.px(to_double(ep.path[k - 1])), f.px(to_double(ep.path[k])), path_color, 1.5 * unit);
          }
          draw_circle(image, f.px(to_double(ep.goal)), 0.03 * f.scale, goal_color, unit);
          draw_circle(image, f.px(to_double(ep.start)), 2.5 * unit, start_color, 2 * unit);
          const int x = row_label_w + c * (tile + gap);
          std::string caption = d.keys[size_t(ep.map)].generator + " ";
          switch (ep.outcome) {
            case Outcome::success: {
              char buf[48];
              std::snprintf(buf, sizeof buf, "success, eff %.2f",
                            path_efficiency(d.oracle[size_t(c)], ep.path_length));
              caption += buf;
              break;
            }
            case Outcome::collision: caption += "collision"; break;
            case Outcome::timeout: caption += "timeout"; break;
            case Outcome::running: caption += "running"; break;
          }
          if (!std::isfinite(d.oracle[size_t(c)])) caption += " (no path)";
          draw_text(sheet, x, y + 2, caption, ink, 1);
          blit(sheet, image, x, y + label_h);
        }
      }
      const std::string path =
          (fs::path(dir) / ("episodes-" + file_safe(label) + "-" + split_name(split) + ".png")).string();
      write_png(sheet, path);
      written.push_back(path);
    }
  }
  return written;
}

}  // namespace hexnav::eval
