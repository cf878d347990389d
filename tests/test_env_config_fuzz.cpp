// The configuration fuzz target (tests/fuzz/env_config_target.h) in the test
// suite: its corpus (inputs the 10-minute libFuzzer runs kept) and a short
// deterministic random run. Only hexnav::Error may escape; a crash or a
// sanitizer report (the asan preset) fails the test run.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <vector>

#include "fuzz/env_config_target.h"

namespace fs = std::filesystem;

TEST_CASE("the configuration fuzz corpus runs without a finding", "[env][hardening][fuzz]") {
  int inputs = 0, built = 0;
  for (const auto& entry : fs::directory_iterator(fs::path(HEXNAV_TEST_DATA) / "fuzz" / "env_config_corpus")) {
    std::ifstream f(entry.path(), std::ios::binary);
    const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    INFO(entry.path().filename().string());
    built += hexnav::fuzz::run_env_config(bytes.data(), bytes.size());
    ++inputs;
  }
  CHECK(inputs >= 20);
  CHECK(built >= 5);           // the corpus reaches the built environment
  CHECK(built <= inputs - 5);  // and the validation's refusals
}

TEST_CASE("random configurations within and beyond the bounds are refused or built, never crash",
          "[env][hardening][fuzz]") {
  std::mt19937_64 rng(14);
  int built = 0;
  const int runs = 400;
  for (int run = 0; run < runs; ++run) {
    std::vector<uint8_t> bytes(16 + rng() % 240);
    for (uint8_t& b : bytes) b = uint8_t(rng());
    // two thirds of the inputs mostly zero bytes (settings left at their defaults), so more of them build
    if (run % 3 != 0) {
      for (uint8_t& b : bytes) b = rng() % 100 < 85 ? 0 : b;
    }
    INFO("run " << run);
    built += hexnav::fuzz::run_env_config(bytes.data(), bytes.size());
  }
  CHECK(built > 10);
  CHECK(built < runs);
}
