#pragma once
#include <stdexcept>
#include <string>

namespace hexnav {

// Every rejected input throws this. The message names the value, where it came
// from and the rule it broke, e.g. "map.json: obstacle 3, vertex 7: x = nan is not finite".
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace hexnav
