#pragma once
// A line plot as a PNG (training curves): one panel, x and y axes with
// labelled ticks, one coloured line per series and a legend.
#include <string>
#include <vector>

#include "render/raster_image.h"

namespace hexnav {

struct PlotSeries {
  std::string label;
  std::vector<double> x, y;  // same length; non-finite points are skipped
  Rgb color{31, 119, 180};
};

struct LinePlot {
  std::string title, x_label, y_label;
  std::vector<PlotSeries> series;
  double y_min = 0, y_max = 1;  // the y range (values outside are clipped to the frame)
  int width = 800, height = 450;
};

Image render_line_plot(const LinePlot& plot);

}  // namespace hexnav
