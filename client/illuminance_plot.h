// False-colour illuminance pictures of calculation objects: a plot of a
// grid's cells (`relight illuminance SCENE --grid NAME -o OUT.png`) and the
// same colours laid over a rendered view (`relight render ... --grid NAME`),
// both with a colour legend in lux, isolux contour lines and the EN 12464-1
// statistics printed on them (docs/cli.md, "Illuminance plots").
//
// The parts are pure functions so tests can check each: the colour map, a
// 5 x 7 bitmap font, contour levels and marching-squares isolines, the
// plot's layout, and the composition. Images are 8-bit sRGB, row 0 at the
// top, ready for WritePng (render.h).
//
// Plot layout (all sizes in pixels; S = the cell size):
//   S = clamp(600 / max(nu, nv), 2, 48) (integer division), so a 100 x 80
//   grid is a 600 x 480 map and a 10 x 8 grid 480 x 384;
//   a margin of 10 around everything; on top the title (scale-2 text, 14
//   high) and a gap of 8; then the map (nu S x nv S, u to the right, v up:
//   cell (iu, iv) is drawn at x = iu S, y = (nv - 1 - iv) S from the map's
//   corner) beside a gap of 12 and the legend (a bar 18 wide, as high as
//   max(map height, 200), lux rising upwards, ticks and scale-2 labels in a
//   column 120 wide, the top label followed by "lx"); a gap of 8 and the
//   statistics line (scale-2 text, 14 high). Height = 10 + 14 + 8 +
//   max(nv S, 200) + 8 + 14 + 10; width = 10 + max(nu S + 12 + 18 + 120,
//   width of the statistics line) + 10. A scale-2 text of n characters is
//   12 n - 2 wide.
//   Cells without a point (polygon grids) are neutral grey (128, 128, 128).
//
// Thread safety: pure functions; they may run on many threads.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "client/render.h"
#include "relight/v1/relight.pb.h"
#include "server/common/status.h"

namespace relight::client {

struct Rgb8 {
  uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb8&) const = default;
};

struct RgbImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // width * height * 3, row 0 at the top

  RgbImage() = default;
  RgbImage(int w, int h, Rgb8 fill);
  Rgb8 At(int x, int y) const;
  // Outside the image: ignored.
  void Set(int x, int y, Rgb8 c);
  // (1 - alpha) * the pixel + alpha * c, per channel.
  void Blend(int x, int y, Rgb8 c, double alpha);
};

// ---------------------------------------------------------- colour map --

// The plots' colour map at t in [0, 1] (clamped; NaN is 0): a perceptual
// sequential map from dark violet through blue and teal to green and
// yellow, its luminance rising strictly with t, so brighter always means
// more light, in grey print as in colour. Defined by nine anchors of this
// project's choosing, interpolated linearly in sRGB.
Rgb8 ColourMap(double t);

// The colour of cells without a point.
inline constexpr Rgb8 kNoPointGrey{128, 128, 128};

// ---------------------------------------------------------------- font --

inline constexpr int kGlyphWidth = 5;
inline constexpr int kGlyphHeight = 7;
inline constexpr int kGlyphAdvance = 6;  // the glyph and one blank column

// A glyph's rows, top first; bit 4 is the leftmost column.
using Glyph = std::array<uint8_t, kGlyphHeight>;

// Every character the font draws (besides the blank space).
std::string_view FontCharacters();

// The glyph of `c`; characters the font lacks are drawn as '?'.
const Glyph& GlyphOf(char c);

// Width in pixels of `text` drawn at `scale` (0 for empty text).
int TextWidth(std::string_view text, int scale = 1);

// Draws `text` with its top-left corner at (x, y), each font pixel a
// scale x scale block; pixels outside the image are dropped.
void DrawText(RgbImage* image, int x, int y, std::string_view text, Rgb8 colour, int scale = 1);

// ------------------------------------------------------------ contours --

// The colour scale and isolux levels for values in [min, max]: a step of
// 1, 2, 2.5 or 5 times a power of ten giving 5 to 8 levels strictly inside
// (min, max) where one does (the largest such step; otherwise the count
// nearest 6: 4 levels 2, 4, 6, 8 for 0..10), the levels (multiples of the
// step), and the legend's range
// [lo, hi] (min and max rounded out to the step) with its ticks (every
// multiple of the step from lo to hi). A constant field gets no levels and
// a range of one step around it ([0, 1] for zeros).
struct ColourScale {
  double lo = 0, hi = 1, step = 1;
  std::vector<double> levels;
  std::vector<double> ticks;
  // Where v falls on the scale, in [0, 1].
  double Fraction(double v) const;
};
ColourScale ScaleFor(double min, double max);

// The isolux levels alone (ScaleFor(min, max).levels).
std::vector<double> ContourLevels(double min, double max);

// A piece of an isoline in cell coordinates: cell (iu, iv)'s centre is
// (iu, iv).
struct ContourSegment {
  double u0 = 0, v0 = 0, u1 = 0, v1 = 0;
};

// Marching squares on the cell-centre values (nu x nv, cell iv * nu + iu;
// NaN: no value, and no line through the squares touching it) for one
// level: the segments where the field, linearly interpolated along the
// squares' edges, equals `level` (a value equal to the level counts as
// above it). Saddles are resolved by the mean of the four corners.
// REQUIRES: values.size() == nu * nv.
std::vector<ContourSegment> ContourSegments(int nu, int nv, std::span<const double> values,
                                            double level);

// ---------------------------------------------------------------- plot --

// A grid's values per cell (NaN where the cell has no point).
struct GridValues {
  int nu = 0, nv = 0;
  std::vector<double> lux;  // nu * nv, cell iv * nu + iu
};

// The grid of a GetCalculations object (with include_points) and the lux of
// its points (CalcResult.lux, in the object's point order). INVALID_ARGUMENT
// for an object that is no grid (nu or nv 0: a point set), and DATA_LOSS
// for cells missing, outside nu x nv, repeated, or not one per value.
StatusOr<GridValues> GridValuesOf(const v1::CalcObjectStatus& object, std::span<const float> lux);

// The statistics printed on the pictures (CalcResult.stats).
struct PlotStats {
  double em = 0, emin = 0, emax = 0, u0 = 0;
};

// "Em 512 lx  Emin 301  Emax 640  U0 0.59": lux with 3 significant digits
// (no exponent from 1 to 99999 lx), U0 with 2 decimals.
std::string StatsText(const PlotStats& stats);

// The plot layout above for an nu x nv grid and a statistics line `stats`.
struct PlotLayout {
  int cell_px = 0;
  int map_x = 0, map_y = 0, map_width = 0, map_height = 0;
  int legend_x = 0, legend_y = 0, legend_height = 0;
  int stats_y = 0;
  int width = 0, height = 0;
};
PlotLayout LayoutFor(int nu, int nv, const std::string& stats);

// The false-colour plot of `grid`: coloured cells, isolux lines, the
// legend, `title` on top and StatsText(stats) below. INVALID_ARGUMENT for
// an empty grid or values that do not match it.
StatusOr<RgbImage> IlluminancePlot(const GridValues& grid, const PlotStats& stats,
                                   const std::string& title);

// ------------------------------------------------------------- overlay --

// A rendered view (8-bit sRGB, `depth` per pixel as LinearImage::depth)
// with the object's points drawn over it in the plot's colours, blended
// 65 % over the picture: each grid cell as its projected quadrilateral,
// each point of a point set as a disc 7 pixels across, hidden where the
// picture shows a surface nearer the eye; grids get their isolux lines
// too. The legend, `title` and the statistics are added around the view as
// in the plot (the view takes the map's place). `object` is a
// GetCalculations entry with include_points; `lux` one value per point.
// INVALID_ARGUMENT for sizes that do not match.
StatusOr<RgbImage> OverlayIlluminance(const RgbImage& view, std::span<const float> depth,
                                      const Camera& camera, const v1::CalcObjectStatus& object,
                                      std::span<const float> lux, const PlotStats& stats,
                                      const std::string& title);

}  // namespace relight::client
