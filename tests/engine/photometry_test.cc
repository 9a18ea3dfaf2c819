#include "server/engine/photometry.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#ifndef RELIGHT_PHOTOMETRY_DATA_DIR
#error "RELIGHT_PHOTOMETRY_DATA_DIR must be defined by the build"
#endif

namespace relight::engine {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180;

std::string ReadData(const std::string& name) {
  std::ifstream in(std::string(RELIGHT_PHOTOMETRY_DATA_DIR) + "/" + name, std::ios::binary);
  EXPECT_TRUE(in) << "cannot open " << name;
  std::ostringstream buf;
  buf << in.rdbuf();
  return buf.str();
}

Photometry Ies(const std::string& name) {
  StatusOr<Photometry> p = Photometry::ParseIes(ReadData(name), name);
  EXPECT_TRUE(p.ok()) << p.status().ToString();
  return p.ok() ? std::move(p).value() : Photometry::Isotropic(0);
}

Photometry Ldt(const std::string& name) {
  StatusOr<Photometry> p = Photometry::ParseEulumdat(ReadData(name), name);
  EXPECT_TRUE(p.ok()) << p.status().ToString();
  return p.ok() ? std::move(p).value() : Photometry::Isotropic(0);
}

// The hand-written test files store 100 + 10 h + v (cd, before multipliers)
// for the h-th stored plane and v-th angle, so every value names its place.
double Stored(int h, int v) { return 100 + 10 * h + v; }

// Checks that the file's own planes and their images under `images` (each a
// map from a stored plane angle to the angles it must also appear at) carry
// the stored values times `scale`, and that midway between two angles of a
// plane the intensity is the mean.
void ExpectPlanes(const Photometry& p, const std::vector<double>& planes,
                  const std::vector<double>& angles, double scale,
                  const std::vector<std::function<double(double)>>& images) {
  for (std::size_t h = 0; h < planes.size(); ++h) {
    for (std::size_t v = 0; v < angles.size(); ++v) {
      const double want = Stored(static_cast<int>(h), static_cast<int>(v)) * scale;
      EXPECT_NEAR(p.IntensityAt(planes[h], angles[v]), want, 1e-9 * want)
          << "file plane " << planes[h] << ", angle " << angles[v];
      for (const auto& image : images) {
        const double at = image(planes[h]);
        EXPECT_NEAR(p.IntensityAt(at, angles[v]), want, 1e-9 * want)
            << "image " << at << " of plane " << planes[h] << ", angle " << angles[v];
      }
      if (v + 1 < angles.size()) {
        const double mid = 0.5 *
                           (Stored(static_cast<int>(h), static_cast<int>(v)) +
                            Stored(static_cast<int>(h), static_cast<int>(v + 1))) *
                           scale;
        EXPECT_NEAR(p.IntensityAt(planes[h], 0.5 * (angles[v] + angles[v + 1])), mid, 1e-9 * mid);
      }
    }
  }
}

// The flux of the interpolated table by brute force (midpoint rule over the
// sphere through IntensityAt): an independent check of flux_lm.
double NumericFlux(const Photometry& p, int steps) {
  const bool c = p.table().type == PhotometricType::kC;
  const double plane_lo = c ? 0 : -180, plane_span = 360;
  const double angle_lo = c ? 0 : -90, angle_span = 180;
  double sum = 0;
  for (int i = 0; i < steps; ++i) {
    const double plane = plane_lo + (i + 0.5) * plane_span / steps;
    for (int j = 0; j < steps; ++j) {
      const double angle = angle_lo + (j + 0.5) * angle_span / steps;
      sum += p.IntensityAt(plane, angle) * (c ? std::sin(angle * kDeg) : std::cos(angle * kDeg));
    }
  }
  return sum * (plane_span * kDeg / steps) * (angle_span * kDeg / steps);
}

double Mirror0(double c) { return 360 - c; }   // about the C0-C180 plane
double Mirror90(double c) { return 180 - c; }  // about the C90-C270 plane
double HalfTurn(double c) { return 180 + c; }  // both: the opposite quadrant
double Negate(double a) { return -a; }         // type B: H -> -H

// ------------------------------------------------------------------ core --

TEST(PhotometryTest, IsotropicFluxIsFourPiI) {
  const Photometry p = Photometry::Isotropic(1000);
  EXPECT_NEAR(p.flux_lm(), 1000, 1e-9);
  EXPECT_NEAR(p.Intensity({0.6, 0, 0.8}), 1000 / (4 * kPi), 1e-12);

  // The same through a table with several planes and angles.
  PhotometricTable t;
  t.planes_deg = {0, 90, 180, 270, 360};
  t.angles_deg = {0, 30, 90, 180};
  t.cd.assign(20, 50.0);
  StatusOr<Photometry> q = Photometry::FromTable(t);
  ASSERT_TRUE(q.ok()) << q.status().ToString();
  EXPECT_NEAR(q->flux_lm(), 4 * kPi * 50, 1e-9);
}

// Regression: a one-angle table was integrated as constant over the sphere
// but looked up as zero away from its one angle.
TEST(PhotometryTest, OneAngleTableIsConstantEverywhere) {
  PhotometricTable t;
  t.planes_deg = {0};
  t.angles_deg = {0};
  t.cd = {10};
  StatusOr<Photometry> p = Photometry::FromTable(t);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_NEAR(p->flux_lm(), 4 * kPi * 10, 1e-9);
  EXPECT_EQ(p->IntensityAt(0, 120), 10);
  EXPECT_EQ(p->Intensity({0, 0, -1}), 10);
}

// Regression: finite candela near DBL_MAX made an infinite flux.
TEST(PhotometryTest, FluxOverflowIsRefused) {
  PhotometricTable t;
  t.planes_deg = {0};
  t.angles_deg = {0, 180};
  t.cd = {1e308, 1e308};
  const StatusOr<Photometry> p = Photometry::FromTable(t);
  ASSERT_FALSE(p.ok());
  EXPECT_EQ(p.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(p.status().message().find("flux overflows"), std::string::npos);
}

TEST(PhotometryTest, LambertianFluxIsPiI0) {
  // I = I0 cos(gamma) at 5 degree steps: the exact integral of the
  // interpolant differs from pi I0 only by the chord error of cos between
  // samples (under 0.1% at 5 degrees).
  PhotometricTable t;
  t.planes_deg = {0};
  for (int g = 0; g <= 90; g += 5) {
    t.angles_deg.push_back(g);
    t.cd.push_back(100 * std::cos(g * kDeg));
  }
  StatusOr<Photometry> p = Photometry::FromTable(t);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_NEAR(p->flux_lm(), kPi * 100, 0.005 * kPi * 100);
  EXPECT_NEAR(p->flux_lm(), NumericFlux(*p, 2000), 1e-5 * p->flux_lm());
}

// ------------------------------------------------------------------- IES --

TEST(PhotometryIesTest, RotationalLambertianMatchesStatedLumensTimesLor) {
  const Photometry p = Ies("lambert_rotational_2002.ies");
  EXPECT_EQ(p.table().format, "IES LM-63-2002");
  EXPECT_EQ(p.table().source_name, "lambert_rotational_2002.ies");
  EXPECT_EQ(p.table().planes_deg, std::vector<double>{0});
  const double i0 = 800 / kPi;
  EXPECT_NEAR(p.IntensityAt(0, 0), i0, 1e-3);
  EXPECT_NEAR(p.IntensityAt(123, 0), i0, 1e-3);  // rotational: any plane
  EXPECT_NEAR(p.Intensity({0, 0, 1}), i0, 1e-3);
  EXPECT_EQ(p.IntensityAt(0, 120), 0);  // the table ends at 90
  EXPECT_EQ(p.table().stated_lumens, 1000);
  // The file was made with LOR 0.8: its flux is 800 lm up to the 5 degree
  // discretisation.
  EXPECT_NEAR(p.flux_lm(), 0.8 * p.table().stated_lumens, 0.005 * 800);
  EXPECT_NEAR(p.flux_lm(), NumericFlux(p, 2000), 1e-5 * p.flux_lm());
}

TEST(PhotometryIesTest, Quadrant1995MultipliesAllThreeFactors) {
  const Photometry p = Ies("quadrant_1995.ies");
  EXPECT_EQ(p.table().format, "IES LM-63-1995");
  // candela multiplier 2 x ballast factor 0.9 x ballast-lamp factor 0.5
  const double scale = 0.9;
  ExpectPlanes(p, {0, 45, 90}, {0, 45, 90}, scale, {Mirror90, HalfTurn, Mirror0});
  EXPECT_EQ(p.table().planes_deg, (std::vector<double>{0, 45, 90, 135, 180, 225, 270, 315, 360}));
  EXPECT_NEAR(p.table().stated_lumens, 2 * 500 * scale, 1e-9);
  EXPECT_NEAR(p.opening().length_m, 1.2, 1e-12);  // along C0
  EXPECT_NEAR(p.opening().width_m, 0.6, 1e-12);   // along C90
  EXPECT_FALSE(p.opening().circular);
  // Midway between planes 0 and 45 at gamma 0: the mean.
  EXPECT_NEAR(p.IntensityAt(22.5, 0), 0.5 * (100 + 110) * scale, 1e-9);
}

TEST(PhotometryIesTest, Bilateral2019IgnoresFileGenerationTypeAndConvertsFeet) {
  const Photometry p = Ies("bilateral_2019.ies");
  EXPECT_EQ(p.table().format, "IES LM-63-2019");
  ExpectPlanes(p, {0, 90, 180}, {0, 30, 60, 90}, 1.0, {Mirror0});
  EXPECT_EQ(p.table().planes_deg, (std::vector<double>{0, 90, 180, 270, 360}));
  EXPECT_EQ(p.IntensityAt(90, 120), 0);
  EXPECT_TRUE(p.opening().circular);  // width = length = -1 ft
  EXPECT_NEAR(p.opening().length_m, 0.3048, 1e-12);
  EXPECT_NEAR(p.opening().width_m, 0.3048, 1e-12);
  EXPECT_EQ(p.table().stated_lumens, 3000);
}

TEST(PhotometryIesTest, BilateralAboutC90C270) {
  const Photometry p = Ies("bilateral90_2002.ies");
  ExpectPlanes(p, {90, 135, 180, 225, 270}, {0, 45, 90}, 1.0, {Mirror90});
  EXPECT_EQ(p.table().planes_deg, (std::vector<double>{0, 45, 90, 135, 180, 225, 270, 315, 360}));
  EXPECT_NEAR(p.opening().height_m, 0.05, 1e-12);
}

TEST(PhotometryIesTest, FullCircleKeptAsIsAndFrameMatchesHeader) {
  const Photometry p = Ies("full_2002.ies");
  ExpectPlanes(p, {0, 90, 180, 270}, {0, 90, 180}, 1.0, {});
  EXPECT_EQ(p.table().planes_deg, (std::vector<double>{0, 90, 180, 270, 360}));
  // Midway between C0 and C90 at gamma 90: the mean of the two planes.
  EXPECT_NEAR(p.IntensityAt(45, 90), 0.5 * (101 + 111), 1e-9);
  // photometry.h: u = C0, v = C90, w = gamma 0.
  EXPECT_NEAR(p.Intensity({1, 0, 0}), Stored(0, 1), 1e-9);
  EXPECT_NEAR(p.Intensity({0, 1, 0}), Stored(1, 1), 1e-9);
  EXPECT_NEAR(p.Intensity({-1, 0, 0}), Stored(2, 1), 1e-9);
  EXPECT_NEAR(p.Intensity({0, -1, 0}), Stored(3, 1), 1e-9);
  EXPECT_NEAR(p.Intensity({0, 0, -1}), Stored(0, 2), 1e-9);
  EXPECT_NEAR(p.flux_lm(), NumericFlux(p, 1440), 1e-4 * p.flux_lm());
}

TEST(PhotometryIesTest, TypeBMirroredInBothAngles) {
  const Photometry p = Ies("type_b_symmetric_2002.ies");
  EXPECT_EQ(p.table().type, PhotometricType::kB);
  EXPECT_EQ(p.table().planes_deg, (std::vector<double>{-90, -45, 0, 45, 90}));
  EXPECT_EQ(p.table().angles_deg, (std::vector<double>{-90, -45, 0, 45, 90}));
  ExpectPlanes(p, {0, 45, 90}, {0, 45, 90}, 1.0, {Negate});
  for (int h = 0; h < 3; ++h) {
    for (int v = 0; v < 3; ++v) {
      EXPECT_EQ(p.IntensityAt(45.0 * h, -45.0 * v), Stored(h, v));
      EXPECT_EQ(p.IntensityAt(-45.0 * h, -45.0 * v), Stored(h, v));
    }
  }
  EXPECT_EQ(p.IntensityAt(120, 0), 0);  // beyond the covered H
  EXPECT_NEAR(p.flux_lm(), NumericFlux(p, 1440), 1e-4 * p.flux_lm());
}

TEST(PhotometryIesTest, TypeBFullAndItsFrame) {
  const Photometry p = Ies("type_b_full_2002.ies");
  ExpectPlanes(p, {-90, 0, 90}, {-90, 0, 90}, 1.0, {});
  // photometry.h: H = atan2(u, w), V = asin(v).
  EXPECT_NEAR(p.Intensity({0, 0, 1}), Stored(1, 1), 1e-9);
  EXPECT_NEAR(p.Intensity({1, 0, 0}), Stored(2, 1), 1e-9);
  EXPECT_NEAR(p.Intensity({-1, 0, 0}), Stored(0, 1), 1e-9);
  EXPECT_NEAR(p.Intensity({0, 1, 0}), Stored(1, 2), 1e-9);
  EXPECT_NEAR(p.Intensity({0, -1, 0}), Stored(1, 0), 1e-9);
}

TEST(PhotometryIesTest, TypeAIsRefused) {
  const StatusOr<Photometry> p = Photometry::ParseIes(ReadData("type_a_2002.ies"), "a.ies");
  ASSERT_FALSE(p.ok());
  EXPECT_EQ(p.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(p.status().message().find("a.ies: line 7: photometric type: type A photometry is "
                                      "not supported"),
            std::string::npos)
      << p.status().message();
}

TEST(PhotometryIesTest, TiltIncludeSpanningLinesAndCommas) {
  const Photometry p = Ies("tilt_include_2002.ies");
  EXPECT_EQ(p.table().tilt_deg, (std::vector<double>{0, 45, 90}));
  EXPECT_EQ(p.table().tilt_factor, (std::vector<double>{1.0, 0.9, 0.7}));
  EXPECT_NEAR(p.TiltFactor(22.5), 0.95, 1e-12);
  EXPECT_NEAR(p.TiltFactor(120), 0.7, 1e-12);  // clamped
  EXPECT_EQ(p.IntensityAt(0, 0), 100);
  EXPECT_EQ(p.IntensityAt(0, 45), 101);
  EXPECT_EQ(p.IntensityAt(0, 90), 102);
}

TEST(PhotometryIesTest, AbsolutePhotometryHasNoStatedLumens) {
  const Photometry p = Ies("absolute_2002.ies");
  EXPECT_EQ(p.table().stated_lumens, -1);
  EXPECT_EQ(p.IntensityAt(0, 45), 101);
}

TEST(PhotometryIesTest, OldFilesWithoutLm63Header) {
  // 1986 (no header line) and 1991 ("IESNA91"): the ballast-lamp factor 0.5
  // is a multiplier there.
  const Photometry p86 = Ies("old_1986.ies");
  EXPECT_EQ(p86.table().format, "IES LM-63-1986");
  EXPECT_EQ(p86.IntensityAt(0, 0), 50);
  EXPECT_EQ(p86.table().stated_lumens, 500);
  const Photometry p91 = Ies("old_1991.ies");
  EXPECT_EQ(p91.table().format, "IES LM-63-1991");
  EXPECT_EQ(p91.IntensityAt(0, 90), 51);
}

// Lines of the base: 1 header, 2 keyword, 3 TILT, 4 counts and sizes, 5
// factors and watts, 6 vertical angles, 7 horizontal angles, 8 candela.
std::string IesWith(int line, const std::string& replacement) {
  std::vector<std::string> lines = {
      "IESNA:LM-63-2002", "[TEST] errors", "TILT=NONE", "1 1000 1 3 1 1 2 0 0 0",
      "1 1 10",           "0 45 90",       "0",         "100 101 102"};
  if (line > 0) lines[static_cast<std::size_t>(line - 1)] = replacement;
  std::string out;
  for (const std::string& l : lines) {
    if (!l.empty()) out += l + "\n";
  }
  return out;
}

TEST(PhotometryIesTest, ErrorsNameLineAndField) {
  ASSERT_TRUE(Photometry::ParseIes(IesWith(0, ""), "e.ies").ok());
  struct Case {
    std::string text;
    std::string want;  // a part of the message
  };
  const Case cases[] = {
      {IesWith(1, "IESNA:LM-63-20x2"), "e.ies: line 1: header: unknown IES version"},
      {IesWith(3, "TILT=lamp.tlt"), "e.ies: line 3: TILT: TILT='lamp.tlt' names a separate"},
      {IesWith(3, ""), "TILT: no TILT= line"},
      {IesWith(4, "0 1000 1 3 1 1 2 0 0 0"), "line 4: number of lamps: 0 is not a whole number"},
      {IesWith(4, "1 0 1 3 1 1 2 0 0 0"), "line 4: lumens per lamp: 0 is neither positive nor -1"},
      {IesWith(4, "1 1000 inf 3 1 1 2 0 0 0"), "line 4: candela multiplier: 'inf' is not finite"},
      {IesWith(4, "1 1000 1 x 1 1 2 0 0 0"), "line 4: number of vertical angles: 'x' is not a"},
      {IesWith(4, "1 1000 1 5000 1 1 2 0 0 0"), "line 4: number of vertical angles: 5000 is not"},
      {IesWith(4, "1 1000 1 3 1e9 1 2 0 0 0"), "line 4: number of horizontal angles"},
      {IesWith(4, "1 1000 1 3 1 4 2 0 0 0"), "line 4: photometric type: 4 is not 1"},
      {IesWith(4, "1 1000 1 3 1 1 3 0 0 0"), "line 4: units type: unknown units type 3"},
      {IesWith(5, "0 1 10"), "line 5: ballast factor: 0 is not positive"},
      {IesWith(6, "0 90 45"), "line 6: vertical angle 3: 45 does not ascend from 90"},
      {IesWith(6, "0 45 190"), "line 6: vertical angle 3: 190 is outside [0, 180]"},
      {IesWith(8, "100 -1 102"),
       "line 8: candela value (horizontal 0, vertical 45): -1 is negative"},
      {IesWith(8, "100 101"),
       "line 8: candela value (horizontal 0, vertical 90): missing (the "
       "file ends)"},
      {IesWith(8, "100 101 1O2"),
       "line 8: candela value (horizontal 0, vertical 90): '1O2' is not"},
      {"", "line 1: TILT: no TILT= line"},
  };
  for (const Case& c : cases) {
    const StatusOr<Photometry> p = Photometry::ParseIes(c.text, "e.ies");
    ASSERT_FALSE(p.ok()) << c.want;
    EXPECT_EQ(p.status().code(), StatusCode::kInvalidArgument) << c.want;
    EXPECT_NE(p.status().message().find(c.want), std::string::npos)
        << "want '" << c.want << "' in: " << p.status().message();
  }
  // Type C planes 0..45 are no LM-63 symmetry.
  const StatusOr<Photometry> odd = Photometry::ParseIes(
      "IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 2 2 1 2 0 0 0\n1 1 10\n0 90\n0 45\n1 2\n3 4\n",
      "odd.ies");
  ASSERT_FALSE(odd.ok());
  EXPECT_NE(odd.status().message().find("odd.ies: line 6: horizontal angles: type C planes run 0 "
                                        "to 45"),
            std::string::npos)
      << odd.status().message();
}

// -------------------------------------------------------------- EULUMDAT --

TEST(PhotometryEulumdatTest, Isym0KeepsEveryPlaneAndWraps) {
  const Photometry p = Ldt("isym0.ldt");
  EXPECT_EQ(p.table().format, "EULUMDAT");
  ExpectPlanes(p, {0, 45, 90, 135, 180, 225, 270, 315}, {0, 30, 60, 90}, 1.0, {});
  EXPECT_EQ(p.table().planes_deg, (std::vector<double>{0, 45, 90, 135, 180, 225, 270, 315, 360}));
  // Between C315 and C360 = C0.
  EXPECT_NEAR(p.IntensityAt(337.5, 0), 0.5 * (Stored(7, 0) + Stored(0, 0)), 1e-9);
  EXPECT_EQ(p.table().stated_lumens, 1000);
  EXPECT_NEAR(p.opening().length_m, 0.6, 1e-12);
  EXPECT_NEAR(p.opening().width_m, 0.2, 1e-12);
}

TEST(PhotometryEulumdatTest, Isym1IsOnePlane) {
  const Photometry p = Ldt("isym1.ldt");
  EXPECT_EQ(p.table().planes_deg, std::vector<double>{0});
  ExpectPlanes(p, {0}, {0, 30, 60, 90}, 1.0, {[](double) { return 200.0; }});
}

TEST(PhotometryEulumdatTest, Isym2MirrorsAboutC0C180WithDecimalCommas) {
  const Photometry p = Ldt("isym2.ldt");
  ExpectPlanes(p, {0, 45, 90, 135, 180}, {0, 30, 60, 90}, 1.0, {Mirror0});
}

TEST(PhotometryEulumdatTest, Isym3StoresC270ThroughC90AndIsAbsolute) {
  const Photometry p = Ldt("isym3.ldt");
  ExpectPlanes(p, {270, 315, 0, 45, 90}, {0, 30, 60, 90}, 1.0, {Mirror90});
  EXPECT_EQ(p.table().stated_lumens, -1);  // number of lamps -1
  EXPECT_TRUE(p.opening().circular);       // luminous width 0
  EXPECT_NEAR(p.opening().length_m, 0.3, 1e-12);
  EXPECT_NEAR(p.opening().width_m, 0.3, 1e-12);
  EXPECT_NEAR(p.opening().height_m, 0.01, 1e-12);
}

TEST(PhotometryEulumdatTest, Isym4QuadrantWithTwoLampSetsAndConversionFactor) {
  const Photometry p = Ldt("isym4.ldt");
  // Lamp sets of 600 and 400 lm: the second is an alternative lamping, so
  // the intensities are for the first; conversion factor 0.5:
  // cd/klm x 0.6 x 0.5.
  ExpectPlanes(p, {0, 45, 90}, {0, 30, 60, 90}, 0.3, {Mirror90, HalfTurn, Mirror0});
  EXPECT_EQ(p.table().stated_lumens, 600);
}

TEST(PhotometryEulumdatTest, LambertianMatchesStatedLumensTimesLorl) {
  const Photometry p = Ldt("lambert_isym1.ldt");
  EXPECT_NEAR(p.IntensityAt(0, 0), 800 / kPi, 1e-3);
  EXPECT_TRUE(p.opening().circular);
  EXPECT_NEAR(p.opening().length_m, 0.15, 1e-12);
  // LORL 80%.
  EXPECT_NEAR(p.flux_lm(), 0.8 * p.table().stated_lumens, 0.005 * 800);
}

std::string LdtWith(const std::string& name, int line, const std::string& replacement,
                    int keep_lines = 0) {
  std::istringstream in(ReadData(name));
  std::string out, l;
  for (int n = 1; std::getline(in, l); ++n) {
    if (keep_lines > 0 && n > keep_lines) break;
    out += (n == line ? replacement : l) + "\n";
  }
  return out;
}

TEST(PhotometryEulumdatTest, ErrorsNameLineAndField) {
  // isym4.ldt, two lamp sets: 26a at lines 27-28, 26b 29-30, 26c 31-32, 26d
  // 33-34, 26e 35-36, 26f 37-38, direct ratios 39-48, C angles 49-56, gamma
  // angles 57-60, intensities from 61.
  ASSERT_TRUE(Photometry::ParseEulumdat(LdtWith("isym4.ldt", 0, ""), "e.ldt").ok());
  struct Case {
    std::string text;
    std::string want;
  };
  const Case cases[] = {
      {"", "e.ldt: line 1: company identification: missing (the file ends)"},
      {LdtWith("isym4.ldt", 3, "7"), "e.ldt: line 3: Isym (symmetry indicator): 7 is not"},
      {LdtWith("isym4.ldt", 4, "6"), "line 4: Mc (number of C planes): 6 is not a multiple of 4"},
      {LdtWith("isym4.ldt", 6, "x"), "line 6: Ng (number of gamma angles): 'x' is not a number"},
      {LdtWith("isym4.ldt", 6, "100000"), "line 6: Ng (number of gamma angles): 100000 is not"},
      {LdtWith("isym4.ldt", 6, ""), "line 6: Ng (number of gamma angles): empty line"},
      {LdtWith("isym4.ldt", 24, "-1"), "line 24: conversion factor: -1 is not positive"},
      {LdtWith("isym4.ldt", 26, "0"), "line 26: n (number of lamp sets): 0 is not"},
      {LdtWith("isym4.ldt", 0, "", 30), "line 31: total luminous flux (set 1): missing"},
      {LdtWith("isym4.ldt", 32, "-400"), "line 32: total luminous flux (set 2): -400 is negative"},
      {LdtWith("isym4.ldt", 51, "100"), "line 51: C angle 3: Isym 4 needs C 90 here, not 100"},
      {LdtWith("isym4.ldt", 52, "40"), "line 52: C angle 4: 40 does not ascend from 90"},
      {LdtWith("isym4.ldt", 58, "0"), "line 58: gamma angle 2: 0 does not ascend from 0"},
      {LdtWith("isym4.ldt", 61, "-5"), "line 61: intensity (C 0, gamma 0): -5 is negative"},
      {LdtWith("isym4.ldt", 62, "abc"), "line 62: intensity (C 0, gamma 30): 'abc' is not"},
      {LdtWith("isym4.ldt", 0, "", 70), "line 71: intensity (C 90, gamma 60): missing"},
  };
  for (const Case& c : cases) {
    const StatusOr<Photometry> p = Photometry::ParseEulumdat(c.text, "e.ldt");
    ASSERT_FALSE(p.ok()) << c.want;
    EXPECT_EQ(p.status().code(), StatusCode::kInvalidArgument) << c.want;
    EXPECT_NE(p.status().message().find(c.want), std::string::npos)
        << "want '" << c.want << "' in: " << p.status().message();
  }
}

}  // namespace
}  // namespace relight::engine
