// Colour scales: a perceptually ordered ramp for continuous values (viridis, sampled) and
// distinct colours for small counts.
import * as THREE from "three";

const VIRIDIS = [
  [0.267, 0.005, 0.329], [0.283, 0.141, 0.458], [0.254, 0.265, 0.530], [0.207, 0.372, 0.553],
  [0.164, 0.471, 0.558], [0.128, 0.567, 0.551], [0.135, 0.659, 0.518], [0.267, 0.749, 0.441],
  [0.478, 0.821, 0.318], [0.741, 0.873, 0.150], [0.993, 0.906, 0.144],
];

// t in [0, 1] -> THREE.Color (clamped; NaN is grey).
export function ramp(t, target = new THREE.Color()) {
  if (!Number.isFinite(t)) return target.setRGB(0.55, 0.55, 0.55);
  const x = Math.min(Math.max(t, 0), 1) * (VIRIDIS.length - 1);
  const i = Math.min(Math.floor(x), VIRIDIS.length - 2);
  const f = x - i;
  const a = VIRIDIS[i], b = VIRIDIS[i + 1];
  return target.setRGB(a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]));
}

export const COUNT_COLOURS = ["#9e9e9e", "#1f77b4", "#2ca02c", "#ff7f0e", "#d62728", "#9467bd"];

export function countColour(n) {
  return new THREE.Color(COUNT_COLOURS[Math.min(n, COUNT_COLOURS.length - 1)]);
}

// A scale over finite values: [lo, hi] from the 2nd and 98th percentiles, so one outlier does
// not flatten the rest.
export function scaleOf(values) {
  const finite = Array.from(values).filter(Number.isFinite).sort((a, b) => a - b);
  if (finite.length === 0) return { lo: 0, hi: 1, of: () => NaN };
  const lo = finite[Math.floor(0.02 * (finite.length - 1))];
  const hi = finite[Math.ceil(0.98 * (finite.length - 1))];
  const span = hi > lo ? hi - lo : 1;
  return { lo, hi, of: (v) => (Number.isFinite(v) ? (v - lo) / span : NaN) };
}

// A CSS gradient of the ramp, for the legend.
export function rampCss() {
  const stops = VIRIDIS.map((c, i) => `rgb(${c.map((x) => Math.round(255 * x)).join(",")}) ${(100 * i) / (VIRIDIS.length - 1)}%`);
  return `linear-gradient(to right, ${stops.join(", ")})`;
}
