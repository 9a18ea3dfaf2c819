// The false-colour map of calculation grids: the CLI's (client/illuminance_plot.cc,
// ColourMap), so a grid looks the same on the page and in `relight illuminance -o x.png`.
// Nine anchors, evenly spaced, each brighter than the one before.
const ANCHORS = [
  [68, 1, 84],
  [72, 36, 117],
  [64, 70, 136],
  [52, 98, 141],
  [38, 128, 142],
  [31, 158, 137],
  [74, 193, 109],
  [160, 218, 57],
  [253, 231, 37],
];

// t in [0, 1] (clamped; NaN is 0) -> [r, g, b] sRGB bytes.
export function colourMap(t) {
  if (!(t > 0)) t = 0;
  t = Math.min(t, 1);
  const x = t * (ANCHORS.length - 1);
  const k = Math.min(ANCHORS.length - 2, Math.floor(x));
  const f = x - k;
  return ANCHORS[k].map((a, i) => Math.round((1 - f) * a + f * ANCHORS[k + 1][i]));
}

// The smallest of 1, 2, 2.5, 5 x 10^k at or above v (v > 0), for a legend's top.
export function niceCeil(v) {
  if (!(v > 0) || !Number.isFinite(v)) return 1;
  const decade = Math.pow(10, Math.floor(Math.log10(v)));
  for (const m of [1, 2, 2.5, 5, 10]) {
    if (m * decade >= v * (1 - 1e-12)) return m * decade;
  }
  return 10 * decade;
}

// A CSS linear-gradient of the map, bottom (0) to top (1).
export function gradientCss() {
  const stops = ANCHORS.map((a, i) => `rgb(${a.join(",")}) ${((100 * i) / (ANCHORS.length - 1)).toFixed(1)}%`);
  return `linear-gradient(to top, ${stops.join(", ")})`;
}
