#include "obs/obs_layout.h"

namespace hexnav {

std::vector<BufferView> observation_layout(const ObsSettings& s, int64_t rows) {
  std::vector<BufferView> out;
  visit_observation(s, ObservationOutputs{}, [&](const auto& outputs, const auto& config) {
    out = layout_of<std::decay_t<decltype(outputs)>>(rows, config);
  });
  return out;
}

ObservationOutputs bind_observation_outputs(const ObsSettings& s, const std::vector<BufferView>& buffers) {
  ObservationOutputs out;
  visit_observation(s, ObservationOutputs{},
                    Overloaded{[&](const HexOutputs&, const HexConfig& c) { out.hex = bind_buffers<HexOutputs>(buffers, c); },
                               [&](const TrisOutputs&, const TrisConfig& c) {
                                 out.tris = bind_buffers<TrisOutputs>(buffers, c);
                               },
                               [&](const RasterOutputs&, const RasterConfig& c) {
                                 out.raster = bind_buffers<RasterOutputs>(buffers, c);
                               }});
  return out;
}

}  // namespace hexnav
