// Photometry: a luminaire's luminous intensity distribution, as read from an
// IES LM-63 or EULUMDAT file (photometry_ies.cc, photometry_eulumdat.cc) or
// made from a table, and what the engine asks of it: the intensity in any
// direction (bilinear over the photometric web), the flux integrated from the
// table, and the size of the luminous opening.
//
// The photometric frame (docs/api.md, "Units and frames"): a unit direction
// d = (u, v, w) in luminaire coordinates has w along the aim (gamma = 0, the
// nadir of a downlight), u along C0 and v along C90, where C angles run
// counter-clockwise seen from behind the luminaire looking along its aim
// (for a downlight aimed at -z with C0 = +x: seen from above, C90 = +y).
// So gamma = acos(w) and C = atan2(v, u).
//
// Type B photometry (floodlights) is kept in its own angles and looked up in
// them: H = atan2(u, w) in [-180, 180] (rotation about the v axis), V =
// asin(v) in [-90, 90] (elevation towards v).
//
// Every table is stored expanded to the full sphere it covers: a file's
// symmetry (rotational, one or two planes) is undone at parse time, so
// IntensityAt never folds angles itself beyond the periodic C wrap.
//
// Thread safety: a Photometry is an immutable value once made; const methods
// are safe from many threads.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "server/common/status.h"
#include "server/common/vec3.h"

namespace relight::engine {

enum class PhotometricType {
  kC,  // C planes about the aim axis, gamma from the aim (0..180)
  kB,  // H planes about the v axis, V elevations (floodlights)
};

// The luminous opening, in the luminaire frame: `length_m` along u (C0),
// `width_m` along v (C90); zero for a point source. A circular opening has
// diameter length_m (== width_m). height_m > 0 is a luminous side height
// (an opening that also emits sideways); kept for reporting.
struct LuminousOpening {
  double length_m = 0;
  double width_m = 0;
  double height_m = 0;
  bool circular = false;
  double size_m() const { return length_m > width_m ? length_m : width_m; }
};

// A table to make a Photometry from (what the parsers produce).
struct PhotometricTable {
  PhotometricType type = PhotometricType::kC;
  // Type C: planes in [0, 360], ascending; the table must cover the whole
  // circle: either one plane (rotationally symmetric) or first 0 and last 360
  // (then the last repeats the first) or the periodic wrap from the last
  // plane back to the first + 360 is interpolated.
  // Type B: H angles ascending in [-180, 180]; outside the covered range the
  // intensity is 0.
  std::vector<double> planes_deg;
  // Type C: gamma in [0, 180] ascending; beyond the last angle the intensity
  // is 0 (a downlight table ending at 90). Type B: V in [-90, 90] ascending.
  std::vector<double> angles_deg;
  // candela, plane-major: cd[p * angles.size() + a]; every value >= 0 and
  // finite. Multipliers are already applied.
  std::vector<double> cd;
  LuminousOpening opening;
  // Optional TILT=INCLUDE table: multipliers by tilt angle (degrees from
  // nadir, ascending), interpolated linearly and clamped.
  std::vector<double> tilt_deg, tilt_factor;
  double stated_lumens = -1;  // the file's lamp flux (all lamps); -1: absolute photometry
  std::string format;         // "IES LM-63-2002", "EULUMDAT", "isotropic", ...
  std::string source_name;    // the file name, for messages
};

class Photometry {
 public:
  // Checks the table (sizes, ranges, monotone angles, finite non-negative
  // values); INVALID_ARGUMENT naming the first bad element.
  static StatusOr<Photometry> FromTable(PhotometricTable table);
  // An isotropic point source of `lumens` (I = lumens / 4 pi in every
  // direction). REQUIRES lumens >= 0 and finite.
  static Photometry Isotropic(double lumens);

  // IES LM-63-1995/2002/2019; type A is refused. INVALID_ARGUMENT naming the
  // line and field (source_name: line N: field: what is wrong).
  static StatusOr<Photometry> ParseIes(std::string_view text, std::string_view source_name);
  // EULUMDAT, symmetry indices 0-4, intensities cd/klm scaled by the lamp
  // flux. Errors as ParseIes.
  static StatusOr<Photometry> ParseEulumdat(std::string_view text, std::string_view source_name);

  // Intensity (cd) towards unit direction `d` in the luminaire frame.
  double Intensity(Vec3 d) const;
  // Intensity in the table's own angles (C/gamma or H/V by type), bilinear.
  double IntensityAt(double plane_deg, double angle_deg) const;
  // The TILT multiplier for a luminaire tilted by `tilt_deg` (1 without a
  // tilt table).
  double TiltFactor(double tilt_deg) const;

  // Total flux (lm) of the distribution, integrated over the sphere from the
  // interpolated table (so it agrees with what Intensity puts on surfaces).
  double flux_lm() const { return flux_lm_; }
  double max_intensity_cd() const { return max_cd_; }
  const PhotometricTable& table() const { return table_; }
  const LuminousOpening& opening() const { return table_.opening; }

 private:
  explicit Photometry(PhotometricTable table);
  double Integrate() const;

  PhotometricTable table_;
  double flux_lm_ = 0;
  double max_cd_ = 0;
};

}  // namespace relight::engine
