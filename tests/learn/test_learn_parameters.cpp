#include "learn_test_util.h"

#include <iostream>
#include <map>

using namespace hexnav::learn;

TEST_CASE("parameter counts are printed per module, and footnote 7 holds at the paper size") {
  std::map<EncoderKind, ParameterReport> paper;
  for (ModelSize size : {ModelSize::paper, ModelSize::small}) {
    for (EncoderKind kind : all_encoder_kinds()) {
      ParameterReport r = parameter_report(kind, model_config(size));
      std::cout << "[" << model_size_name(size) << "] " << format_parameter_report(r);
      int64_t sum = 0;
      for (const auto& row : r.modules) sum += row.count;
      CHECK(sum == r.actor_total + r.critic_total);
      CHECK(r.actor_encoder < r.actor_total);
      if (size == ModelSize::paper) paper[kind] = r;
    }
  }
  // Footnote 7: HEX-PMA and IMPOOLA have closely matched counts (here:
  // within 50 %), IMPALA has more (its flatten).
  const double pma = double(paper[EncoderKind::hex_pma].actor_encoder);
  const double impoola = double(paper[EncoderKind::impoola].actor_encoder);
  const double impala = double(paper[EncoderKind::impala].actor_encoder);
  INFO("encoders: HEX-PMA " << pma << ", IMPOOLA " << impoola << ", IMPALA " << impala);
  CHECK(std::abs(pma - impoola) <= 0.5 * impoola);
  CHECK(impala > impoola);
  const double pma_actor = double(paper[EncoderKind::hex_pma].actor_total);
  const double impoola_actor = double(paper[EncoderKind::impoola].actor_total);
  CHECK(std::abs(pma_actor - impoola_actor) <= 0.5 * impoola_actor);
  CHECK(paper[EncoderKind::impala].actor_total > paper[EncoderKind::impoola].actor_total);
}
