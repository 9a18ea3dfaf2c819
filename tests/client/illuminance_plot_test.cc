// Unit tests of the false-colour illuminance pictures
// (client/illuminance_plot.h): the colour map's ends and monotone
// luminance, the font's glyphs, contour levels and marching-squares
// isolines on hand-made fields, the plot's layout, legend and grey empty
// cells, grids from GetCalculations answers, and overlays on a view.
#include "client/illuminance_plot.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <set>

namespace relight::client {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double Linear(uint8_t c) {
  const double v = c / 255.0;
  return v <= 0.04045 ? v / 12.92 : std::pow((v + 0.055) / 1.055, 2.4);
}

double Luminance(Rgb8 c) {
  return 0.2126 * Linear(c.r) + 0.7152 * Linear(c.g) + 0.0722 * Linear(c.b);
}

// ---------------------------------------------------------- colour map --

TEST(ColourMapTest, EndsAreDarkVioletAndBrightYellow) {
  const Rgb8 lo = ColourMap(0), hi = ColourMap(1);
  EXPECT_LT(Luminance(lo), 0.03);
  EXPECT_GT(Luminance(hi), 0.7);
  EXPECT_GT(lo.b, lo.g);  // violet: blue and red over green
  EXPECT_GT(lo.r, lo.g);
  EXPECT_GT(hi.r, hi.b);  // yellow
  EXPECT_GT(hi.g, hi.b);
  // Clamped outside [0, 1]; NaN is the low end.
  EXPECT_EQ(ColourMap(-3), lo);
  EXPECT_EQ(ColourMap(7), hi);
  EXPECT_EQ(ColourMap(kNaN), lo);
}

TEST(ColourMapTest, LuminanceRisesMonotonically) {
  double previous = -1;
  for (int i = 0; i <= 100; ++i) {
    const double y = Luminance(ColourMap(i / 100.0));
    EXPECT_GT(y, previous) << "t = " << i / 100.0;
    previous = y;
  }
  // At 8 bits neighbours may tie, never fall by more than a rounding step.
  previous = -1;
  for (int i = 0; i <= 1000; ++i) {
    const double y = Luminance(ColourMap(i / 1000.0));
    EXPECT_GT(y, previous - 2e-3) << "t = " << i / 1000.0;
    previous = y;
  }
  // Not grey: the middle is a saturated teal, unlike the empty cells.
  const Rgb8 mid = ColourMap(0.5);
  EXPECT_GT(mid.g, mid.r + 50);
  EXPECT_NE(mid, kNoPointGrey);
}

// ---------------------------------------------------------------- font --

TEST(FontTest, EveryGlyphIsDrawnAndDistinct) {
  const std::string_view chars = FontCharacters();
  for (char c : std::string_view("0123456789.,=/-:xEminaxUlLXYZ?")) {
    EXPECT_NE(chars.find(c), std::string_view::npos) << "missing '" << c << "'";
  }
  for (char c = 'A'; c <= 'Z'; ++c) EXPECT_NE(chars.find(c), std::string_view::npos) << c;
  for (char c = 'a'; c <= 'z'; ++c) EXPECT_NE(chars.find(c), std::string_view::npos) << c;
  std::set<Glyph> distinct;
  for (char c : chars) {
    const Glyph& g = GlyphOf(c);
    int lit = 0;
    for (uint8_t row : g) {
      EXPECT_EQ(row >> kGlyphWidth, 0) << "glyph '" << c << "' wider than " << kGlyphWidth;
      lit += __builtin_popcount(row);
    }
    EXPECT_GT(lit, 0) << "glyph '" << c << "' is empty";
    distinct.insert(g);
  }
  // Every glyph differs from every other ('O' and '0' included).
  EXPECT_EQ(distinct.size(), chars.size());
  // A space is blank; an unknown character is drawn as '?'.
  for (uint8_t row : GlyphOf(' ')) EXPECT_EQ(row, 0);
  EXPECT_EQ(GlyphOf('~'), GlyphOf('?'));
}

TEST(FontTest, TextIsDrawnAtItsPlaceAndScale) {
  EXPECT_EQ(TextWidth(""), 0);
  EXPECT_EQ(TextWidth("Em", 1), 11);
  EXPECT_EQ(TextWidth("Em", 2), 22);
  RgbImage img(40, 20, {255, 255, 255});
  DrawText(&img, 2, 3, "1", {0, 0, 0}, 2);
  // '1' has its stem in the middle column (2): font pixel (2, 0) is image
  // pixels x 6..7, y 3..4.
  EXPECT_EQ(img.At(6, 3), (Rgb8{0, 0, 0}));
  EXPECT_EQ(img.At(7, 4), (Rgb8{0, 0, 0}));
  EXPECT_EQ(img.At(2, 3), (Rgb8{255, 255, 255}));  // its top row's first column is blank
  EXPECT_EQ(img.At(1, 1), (Rgb8{255, 255, 255}));
  DrawText(&img, 35, 15, "888", {0, 0, 0}, 1);  // off the edge: clipped, no crash
}

// ------------------------------------------------------------ contours --

TEST(ContourTest, LevelsAreRoundAndFiveToEight) {
  for (auto [lo, hi] : std::vector<std::pair<double, double>>{
           {0, 12.1}, {0, 19.9}, {301, 640}, {0.013, 0.9}, {100, 170}, {300, 676.1}, {4, 1.3e4}}) {
    const ColourScale s = ScaleFor(lo, hi);
    EXPECT_GE(s.levels.size(), 5u) << lo << ".." << hi;
    EXPECT_LE(s.levels.size(), 8u) << lo << ".." << hi;
    // 1, 2, 2.5 or 5 times a power of ten.
    const double m = s.step / std::pow(10.0, std::floor(std::log10(s.step) + 1e-9));
    EXPECT_TRUE(std::abs(m - 1) < 1e-9 || std::abs(m - 2) < 1e-9 || std::abs(m - 2.5) < 1e-9 ||
                std::abs(m - 5) < 1e-9)
        << "step " << s.step;
    for (double l : s.levels) {
      EXPECT_GT(l, lo);
      EXPECT_LT(l, hi);
      EXPECT_NEAR(l / s.step, std::round(l / s.step), 1e-9);
    }
    EXPECT_LE(s.lo, lo);
    EXPECT_GE(s.hi, hi);
    EXPECT_EQ(s.ticks.front(), s.lo);
    EXPECT_NEAR(s.ticks.back(), s.hi, 1e-9 * s.hi);
  }
  // No round step gives 5 to 8 levels inside (0, 10): the nearest count.
  EXPECT_EQ(ContourLevels(0, 10), (std::vector<double>{2, 4, 6, 8}));
  // Levels a rounding error above the minimum are not inside.
  for (double l : ContourLevels(27.5, 27.6)) EXPECT_GT(l, 27.5 + 1e-6);
  const ColourScale office = ScaleFor(301, 640);
  EXPECT_EQ(office.step, 50);
  EXPECT_EQ(office.levels, (std::vector<double>{350, 400, 450, 500, 550, 600}));
  EXPECT_EQ(office.lo, 300);
  EXPECT_EQ(office.hi, 650);
  // A constant field: no lines, a one-step legend around it.
  const ColourScale flat = ScaleFor(27.5, 27.5);
  EXPECT_TRUE(flat.levels.empty());
  EXPECT_LE(flat.lo, 27.5);
  EXPECT_GT(flat.hi, 27.5);
  const ColourScale dark = ScaleFor(0, 0);
  EXPECT_EQ(dark.lo, 0);
  EXPECT_EQ(dark.hi, 1);
}

TEST(ContourTest, LinearRampGivesStraightIsolinesAtTheRightCells) {
  // value = iu on a 10 x 5 grid: the isoline at 3.5 is the straight line
  // u = 3.5 from v = 0 to v = 4, through the squares between columns 3 and 4.
  const int nu = 10, nv = 5;
  std::vector<double> v(nu * nv);
  for (int iv = 0; iv < nv; ++iv) {
    for (int iu = 0; iu < nu; ++iu) v[iv * nu + iu] = iu;
  }
  const std::vector<ContourSegment> segs = ContourSegments(nu, nv, v, 3.5);
  ASSERT_EQ(segs.size(), static_cast<std::size_t>(nv - 1));
  double length = 0;
  for (const ContourSegment& s : segs) {
    EXPECT_DOUBLE_EQ(s.u0, 3.5);
    EXPECT_DOUBLE_EQ(s.u1, 3.5);
    length += std::abs(s.v1 - s.v0);
  }
  EXPECT_DOUBLE_EQ(length, nv - 1);
  // Interpolated between cell centres: 3.25 is a quarter of the way from 3 to 4.
  for (const ContourSegment& s : ContourSegments(nu, nv, v, 3.25)) EXPECT_DOUBLE_EQ(s.u0, 3.25);
  // A ramp along v gives horizontal lines.
  std::vector<double> w(nu * nv);
  for (int iv = 0; iv < nv; ++iv) {
    for (int iu = 0; iu < nu; ++iu) w[iv * nu + iu] = 10.0 * iv;
  }
  const std::vector<ContourSegment> rows = ContourSegments(nu, nv, w, 25);
  ASSERT_EQ(rows.size(), static_cast<std::size_t>(nu - 1));
  for (const ContourSegment& s : rows) {
    EXPECT_DOUBLE_EQ(s.v0, 2.5);
    EXPECT_DOUBLE_EQ(s.v1, 2.5);
  }
  // Levels outside the field: nothing.
  EXPECT_TRUE(ContourSegments(nu, nv, v, 9.5).empty());
  EXPECT_TRUE(ContourSegments(nu, nv, v, -1).empty());
}

TEST(ContourTest, PeakIsClosedAndEmptyCellsStopLines) {
  // A peak in the middle of a 5 x 5 field: the isoline around it is closed,
  // every endpoint shared by two segments.
  std::vector<double> v(25, 0.0);
  v[2 * 5 + 2] = 10;
  const std::vector<ContourSegment> ring = ContourSegments(5, 5, v, 5);
  EXPECT_EQ(ring.size(), 4u);
  std::map<std::pair<double, double>, int> ends;
  for (const ContourSegment& s : ring) {
    ++ends[{s.u0, s.v0}];
    ++ends[{s.u1, s.v1}];
  }
  for (const auto& [p, count] : ends) EXPECT_EQ(count, 2) << p.first << "," << p.second;
  // NaN cells (no point) get no lines through their squares.
  std::vector<double> ramp(4 * 3);
  for (int k = 0; k < 12; ++k) ramp[k] = k % 4;
  ramp[0] = kNaN;  // cell (0, 0)
  for (const ContourSegment& s : ContourSegments(4, 3, ramp, 0.5)) EXPECT_GE(s.v0, 1.0);
  EXPECT_EQ(ContourSegments(4, 3, ramp, 0.5).size(), 1u);
}

// ---------------------------------------------------------------- plot --

GridValues Ramp(int nu, int nv) {
  GridValues g;
  g.nu = nu;
  g.nv = nv;
  for (int iv = 0; iv < nv; ++iv) {
    for (int iu = 0; iu < nu; ++iu) g.lux.push_back(300 + 3.4 * iu + 0.5 * iv);
  }
  return g;
}

Rgb8 CellColour(const RgbImage& img, const PlotLayout& l, int nv, int iu, int iv) {
  return img.At(l.map_x + iu * l.cell_px + 1, l.map_y + (nv - 1 - iv) * l.cell_px + 1);
}

TEST(PlotTest, LayoutScalesCellsUpToAReadableImage) {
  const std::string stats = StatsText({512, 301, 640, 0.59});
  EXPECT_EQ(stats, "Em 512 lx  Emin 301  Emax 640  U0 0.59");
  const PlotLayout big = LayoutFor(100, 80, stats);
  EXPECT_EQ(big.cell_px, 6);
  EXPECT_EQ(big.map_width, 600);
  EXPECT_EQ(big.map_height, 480);
  EXPECT_EQ(big.height, 10 + 14 + 8 + 480 + 8 + 14 + 10);
  EXPECT_EQ(big.width, 10 + 600 + 12 + 18 + 120 + 10);
  const PlotLayout small = LayoutFor(10, 8, stats);
  EXPECT_EQ(small.cell_px, 48);
  EXPECT_EQ(small.height, 10 + 14 + 8 + 384 + 8 + 14 + 10);
  // Three cells: the legend sets the height, the statistics the width.
  const PlotLayout tiny = LayoutFor(3, 1, stats);
  EXPECT_EQ(tiny.cell_px, 48);
  EXPECT_EQ(tiny.height, 10 + 14 + 8 + 200 + 8 + 14 + 10);
  EXPECT_EQ(tiny.width, 10 + TextWidth(stats, 2) + 10);
  EXPECT_EQ(LayoutFor(2000, 3, stats).cell_px, 2);
}

TEST(PlotTest, CellsLegendContoursAndStatistics) {
  const GridValues g = Ramp(100, 80);
  const PlotStats stats{512, 301, 640, 0.59};
  auto plot = IlluminancePlot(g, stats, "desk: illuminance");
  ASSERT_TRUE(plot.ok()) << plot.status().ToString();
  const PlotLayout l = LayoutFor(100, 80, StatsText(stats));
  EXPECT_EQ(plot->width, l.width);
  EXPECT_EQ(plot->height, l.height);
  EXPECT_EQ(plot->rgb.size(), 3u * l.width * l.height);
  // The brightest cell is the brightest colour; the darkest the darkest.
  EXPECT_GT(Luminance(CellColour(*plot, l, 80, 99, 79)),
            Luminance(CellColour(*plot, l, 80, 50, 40)));
  EXPECT_GT(Luminance(CellColour(*plot, l, 80, 50, 40)), Luminance(CellColour(*plot, l, 80, 0, 0)));
  // v is up: row iv = 0 is at the bottom of the map, brighter to the right.
  EXPECT_EQ(CellColour(*plot, l, 80, 0, 0), plot->At(l.map_x + 1, l.map_y + l.map_height - 2));
  // The legend bar: its colours run from the map's top colour at the top
  // to its bottom colour at the bottom, framed in black.
  const int bar_x = l.legend_x + 9;
  EXPECT_EQ(plot->At(bar_x, l.legend_y), ColourMap(1));
  EXPECT_EQ(plot->At(bar_x, l.legend_y + l.legend_height - 1), ColourMap(0));
  EXPECT_EQ(plot->At(bar_x, l.legend_y - 1), (Rgb8{0, 0, 0}));
  // Tick labels to the right of the bar: dark pixels there.
  int ink = 0;
  for (int y = l.legend_y - 8; y < l.legend_y + l.legend_height + 8; ++y) {
    for (int x = l.legend_x + 26; x < l.width - 10; ++x) ink += plot->At(x, y) == Rgb8{0, 0, 0};
  }
  EXPECT_GT(ink, 200) << "no tick labels";
  // The statistics line and the title are printed.
  int stats_ink = 0, title_ink = 0;
  for (int x = 0; x < l.width; ++x) {
    for (int y = l.stats_y; y < l.stats_y + 14; ++y) stats_ink += plot->At(x, y) == Rgb8{0, 0, 0};
    for (int y = 10; y < 24; ++y) title_ink += plot->At(x, y) == Rgb8{0, 0, 0};
  }
  EXPECT_GT(stats_ink, 300);
  EXPECT_GT(title_ink, 100);
  // Isolux lines: the ramp crosses 350 .. 600 in 50 lx steps, so some map
  // pixels carry the contour colour.
  int contour = 0;
  for (int y = l.map_y; y < l.map_y + l.map_height; ++y) {
    for (int x = l.map_x; x < l.map_x + l.map_width; ++x) {
      contour += plot->At(x, y) == Rgb8{20, 20, 20};
    }
  }
  EXPECT_GT(contour, 5 * 80 * 6 / 2) << "expected about 5 vertical isolines";
}

TEST(PlotTest, CellsWithoutAPointAreGrey) {
  GridValues g = Ramp(6, 4);
  g.lux[0] = kNaN;          // (0, 0)
  g.lux[3 * 6 + 5] = kNaN;  // (5, 3)
  auto plot = IlluminancePlot(g, {1, 1, 2, 1}, "poly");
  ASSERT_TRUE(plot.ok());
  const PlotLayout l = LayoutFor(6, 4, StatsText({1, 1, 2, 1}));
  EXPECT_EQ(CellColour(*plot, l, 4, 0, 0), kNoPointGrey);
  EXPECT_EQ(CellColour(*plot, l, 4, 5, 3), kNoPointGrey);
  EXPECT_NE(CellColour(*plot, l, 4, 1, 0), kNoPointGrey);
}

TEST(PlotTest, BadGridsAreInvalidArgument) {
  EXPECT_EQ(IlluminancePlot(GridValues{}, {}, "").status().code(), StatusCode::kInvalidArgument);
  GridValues g = Ramp(4, 3);
  g.lux.pop_back();
  EXPECT_EQ(IlluminancePlot(g, {}, "").status().code(), StatusCode::kInvalidArgument);
}

v1::CalcObjectStatus WorkPlaneStatus(int nu, int nv, double cell) {
  v1::CalcObjectStatus o;
  o.mutable_object()->set_name("desk");
  o.mutable_object()->mutable_workplane()->set_height_m(0.8);
  o.set_nu(static_cast<uint32_t>(nu));
  o.set_nv(static_cast<uint32_t>(nv));
  o.set_cell_u_m(cell);
  o.set_cell_v_m(cell);
  o.mutable_u_dir()->set_x(1);
  o.mutable_v_dir()->set_y(1);
  o.mutable_origin_m()->set_z(0.8);
  for (int iv = 0; iv < nv; ++iv) {
    for (int iu = 0; iu < nu; ++iu) {
      o.add_positions_m((iu + 0.5) * cell);
      o.add_positions_m((iv + 0.5) * cell);
      o.add_positions_m(0.8);
      o.add_normals(0);
      o.add_normals(0);
      o.add_normals(1);
      o.add_areas_m2(cell * cell);
      o.add_cells(static_cast<uint32_t>(iv * nu + iu));
    }
  }
  o.set_num_points(static_cast<uint32_t>(nu * nv));
  return o;
}

TEST(GridValuesTest, FromAGetCalculationsAnswer) {
  v1::CalcObjectStatus o = WorkPlaneStatus(3, 2, 0.5);
  // A polygon grid's answer skips cells: keep cells 0, 2, 4, 5 only.
  v1::CalcObjectStatus poly = o;
  poly.clear_cells();
  for (uint32_t c : {0u, 2u, 4u, 5u}) poly.add_cells(c);
  const std::vector<float> lux = {10, 20, 30, 40};
  auto g = GridValuesOf(poly, lux);
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  EXPECT_EQ(g->nu, 3);
  EXPECT_EQ(g->nv, 2);
  EXPECT_EQ(g->lux[0], 10);
  EXPECT_TRUE(std::isnan(g->lux[1]));
  EXPECT_EQ(g->lux[2], 20);
  EXPECT_TRUE(std::isnan(g->lux[3]));
  EXPECT_EQ(g->lux[5], 40);
  // Errors: a point set, a count mismatch, a cell outside or repeated.
  v1::CalcObjectStatus points;
  points.mutable_object()->mutable_points();
  EXPECT_EQ(GridValuesOf(points, {}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(GridValuesOf(poly, std::vector<float>{1, 2}).status().code(), StatusCode::kDataLoss);
  poly.set_cells(3, 6);
  EXPECT_EQ(GridValuesOf(poly, lux).status().code(), StatusCode::kDataLoss);
  poly.set_cells(3, 0);
  EXPECT_EQ(GridValuesOf(poly, lux).status().code(), StatusCode::kDataLoss);
}

// ------------------------------------------------------------- overlay --

TEST(OverlayTest, ColoursTheGridWhereItIsSeenAndKeepsTheLegend) {
  // A 4 x 4 m work plane at z = 0.8 seen from straight above its centre;
  // the view is a mid-grey floor at z = 0 (depth 10.0 everywhere).
  const v1::CalcObjectStatus o = WorkPlaneStatus(8, 8, 0.5);
  Camera cam;
  cam.eye = {2, 2, 9.2};
  cam.target = {2, 2, 0};
  cam.up = {0, 1, 0};
  cam.vertical_fov_deg = 40;
  const int w = 120, h = 120;
  RgbImage view(w, h, {100, 100, 100});
  std::vector<float> depth(w * h, 9.2f);
  std::vector<float> lux(64);
  for (int k = 0; k < 64; ++k) lux[k] = static_cast<float>(100 + 10 * (k % 8));
  const PlotStats stats{135, 100, 170, 0.74};
  auto img = OverlayIlluminance(view, depth, cam, o, lux, stats, "desk");
  ASSERT_TRUE(img.ok()) << img.status().ToString();
  const std::string text = StatsText(stats);
  EXPECT_EQ(img->height, 10 + 14 + 8 + 200 + 8 + 14 + 10);
  EXPECT_EQ(img->width, 10 + std::max(w + 12 + 18 + 120, TextWidth(text, 2)) + 10);
  // The centre of the view shows the grid (blended colour, not the grey);
  // the corners, outside the grid's 4 m at 8.4 m away, keep the grey.
  const int ox = 10, oy = 32;
  EXPECT_NE(img->At(ox + w / 2, oy + h / 2), (Rgb8{100, 100, 100}));
  EXPECT_EQ(img->At(ox + 1, oy + 1), (Rgb8{100, 100, 100}));
  // Brighter to the right: looking down (-z) with +y up, +x is on the right.
  EXPECT_GT(Luminance(img->At(ox + w / 2 + 20, oy + h / 2 + 3)),
            Luminance(img->At(ox + w / 2 - 20, oy + h / 2 + 3)));
  // Something nearer the eye than the plane hides it.
  std::vector<float> near(w * h, 2.0f);
  auto hidden = OverlayIlluminance(view, near, cam, o, lux, stats, "desk");
  ASSERT_TRUE(hidden.ok());
  EXPECT_EQ(hidden->At(ox + w / 2, oy + h / 2), (Rgb8{100, 100, 100}));
  // The legend bar is there.
  EXPECT_EQ(img->At(ox + w + 12 + 9, oy), ColourMap(1));
  // Mismatched sizes are refused.
  EXPECT_EQ(OverlayIlluminance(view, std::vector<float>(3), cam, o, lux, stats, "").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(
      OverlayIlluminance(view, depth, cam, o, std::vector<float>(2), stats, "").status().code(),
      StatusCode::kInvalidArgument);
}

TEST(OverlayTest, ProjectMatchesTheRenderersFrame) {
  Camera cam;
  cam.eye = {0, 0, -5};
  cam.target = {0, 0, 0};
  cam.up = {0, 1, 0};
  auto centre = Project(cam, 200, 100, {0, 0, 0});
  ASSERT_TRUE(centre.has_value());
  EXPECT_NEAR(centre->x, 100, 1e-9);
  EXPECT_NEAR(centre->y, 50, 1e-9);
  EXPECT_NEAR(centre->distance_m, 5, 1e-12);
  // Up is up in the picture; +x is on the left (right = forward x up = -x),
  // as in RenderTest's Cornell box convention.
  EXPECT_LT(Project(cam, 200, 100, {0, 1, 0})->y, 50);
  EXPECT_LT(Project(cam, 200, 100, {1, 0, 0})->x, 100);
  // The top edge of the field of view maps to y = 0.
  const double top = 5 * std::tan(20 * std::acos(-1.0) / 180);
  EXPECT_NEAR(Project(cam, 200, 100, {0, top, 0})->y, 0, 1e-9);
  EXPECT_FALSE(Project(cam, 200, 100, {0, 0, -6}).has_value());  // behind the eye
}

}  // namespace
}  // namespace relight::client
