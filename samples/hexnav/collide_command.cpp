#include "collide_command.h"

#include <nlohmann/json.hpp>

#include <cstddef>
#include <cstdint>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "core/error.h"
#include "cpu/embree_collider.h"
#include "maps/map_io.h"
#include "maps/prepared.h"

namespace hexnav::cli {
namespace {

constexpr std::size_t kMaxStdinBytes = std::size_t(256) << 20;  // the input's bound

using json = nlohmann::json;

struct Segment {
  Vec2 p, q;
};

// Reads [[x0, y0, x1, y1], ...] as SAX events: every error names the segment
// it occurs in, no document tree is built, and nothing deeper than a segment
// is followed.
class SegmentReader final : public json::json_sax_t {
 public:
  explicit SegmentReader(std::string where) : m_where(std::move(where)) {}
  std::vector<Segment> segments;

  bool null() override { return other("null"); }
  bool boolean(bool) override { return other("a boolean"); }
  bool number_integer(number_integer_t v) override { return number(double(v), std::to_string(v)); }
  bool number_unsigned(number_unsigned_t v) override { return number(double(v), std::to_string(v)); }
  bool number_float(number_float_t v, const string_t& text) override { return number(v, text); }
  bool string(string_t&) override { return other("a string"); }
  bool binary(binary_t&) override { return other("binary data"); }
  bool start_object(std::size_t) override { return other("an object"); }
  bool key(string_t&) override { return true; }
  bool end_object() override { return true; }

  bool start_array(std::size_t) override {
    if (m_depth == 2) fail(segment_text() + ": " + value_name() + " is an array, not a number");
    if (m_depth == 1) m_values = 0;
    ++m_depth;
    return true;
  }
  bool end_array() override {
    if (m_depth == 2) {
      if (m_values != 4) {
        fail(segment_text() + ": has " + std::to_string(m_values) + (m_values == 1 ? " value" : " values") +
             ", expected 4 numbers [x0, y0, x1, y1]");
      }
      segments.push_back({{m_xy[0], m_xy[1]}, {m_xy[2], m_xy[3]}});
    }
    --m_depth;
    return true;
  }

  bool parse_error(std::size_t byte, const std::string& token, const nlohmann::detail::exception& e) override {
    // nlohmann's what() is "[json.exception.parse_error.101] parse error at line L, column C: DETAIL"
    std::string detail = e.what(), at = "byte " + std::to_string(byte);
    const std::size_t p = detail.find("] ");
    if (p != std::string::npos) detail = detail.substr(p + 2);
    const std::size_t line = detail.find("at line "), colon = detail.find(": ", line);
    if (line != std::string::npos && colon != std::string::npos) {
      at = detail.substr(line + 3, colon - line - 3);
      detail = detail.substr(colon + 2);
    }
    const std::string in = m_depth >= 1 ? segment_text() + ": " : std::string();
    if (e.id == 406) fail(in + "number " + token + " overflows: not a finite number");
    fail(in + "malformed JSON at " + at + ": " + detail);
  }

 private:
  [[noreturn]] void fail(const std::string& what) const { throw Error(m_where + ": " + what); }

  std::string segment_text() const { return "segment " + std::to_string(segments.size()); }
  std::string value_name() const {
    static const char* const names[] = {"x0", "y0", "x1", "y1"};
    return m_values < 4 ? names[m_values] : "value " + std::to_string(m_values);
  }

  bool other(const char* what) {
    if (m_depth == 0) fail(std::string("expected a JSON array of segments [[x0, y0, x1, y1], ...], got ") + what);
    if (m_depth == 1) fail(segment_text() + ": is " + what + ", expected an array [x0, y0, x1, y1]");
    fail(segment_text() + ": " + value_name() + " is " + what + ", not a number");
  }

  bool number(double v, const std::string& text) {
    if (m_depth < 2) other("a number");
    const float f = float(v);
    if (!std::isfinite(f)) fail(segment_text() + ": " + value_name() + " = " + text + " is not a finite float32 number");
    if (m_values < 4) m_xy[m_values] = f;
    ++m_values;
    return true;
  }

  std::string m_where;
  int m_depth = 0;   // 0 outside, 1 in the list, 2 in a segment
  int m_values = 0;  // values read in the current segment
  float m_xy[4] = {0, 0, 0, 0};
};

std::string read_stdin() {
  std::string text;
  char buf[1 << 16];
  while (std::cin.read(buf, sizeof buf) || std::cin.gcount() > 0) {
    text.append(buf, std::size_t(std::cin.gcount()));
    if (text.size() > kMaxStdinBytes) {
      throw Error("stdin: more than " + std::to_string(kMaxStdinBytes) + " bytes of segments");
    }
  }
  if (std::cin.bad()) throw Error("stdin: read error");
  return text;
}

int run_collide(const std::string& file) {
  const Map map = load_map(file);
  const std::string text = read_stdin();
  SegmentReader reader("stdin");
  json::sax_parse(text, &reader);
  const PreparedMap prepared = prepare_map(map);
  const EmbreeCollider collider(prepared, file);
  const std::vector<Segment>& seg = reader.segments;
  std::vector<Vec2> p(seg.size()), q(seg.size());
  for (std::size_t i = 0; i < seg.size(); ++i) {
    p[i] = seg[i].p;
    q[i] = seg[i].q;
  }
  std::vector<uint8_t> blocked(seg.size());
  collider.blocked_batch(p.data(), q.data(), blocked.data(), int64_t(seg.size()));
  json out = json::array();
  for (uint8_t b : blocked) out.push_back(b != 0);
  std::cout << out.dump() << "\n";
  return kExitOk;
}

}  // namespace

void add_collide_command(CLI::App& app, Action* action) {
  auto file = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand(
      "collide",
      "Read segments [[x0,y0,x1,y1], ...] as JSON on stdin; print which are blocked (leave D or meet an obstacle)");
  cmd->add_option("--map", *file, "Map file (hexnav-map/1 or GeoJSON)")->required();
  cmd->callback([file, action] { *action = [file] { return run_collide(*file); }; });
}

}  // namespace hexnav::cli
