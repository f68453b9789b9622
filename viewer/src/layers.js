// The scene's layers as three.js objects: mesh, influence volume and window, heat map, index
// cells, BVH boxes at one depth, the picked node with its children, and ray segments.
import * as THREE from "three";
import { countColour, ramp } from "./colormap.js";

const BOX_EDGES = [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6], [3, 7]];

function corner(lo, hi, k) {
  return [k & 1 ? hi[0] : lo[0], k & 2 ? hi[1] : lo[1], k & 4 ? hi[2] : lo[2]];
}

// Line segments along the 12 edges of each box, coloured per box.
function boxEdges(boxes, colours, material) {
  const positions = new Float32Array(boxes.length * 24 * 3);
  const rgb = new Float32Array(boxes.length * 24 * 3);
  boxes.forEach(([lo, hi], b) => {
    BOX_EDGES.forEach(([i, j], e) => {
      const o = (b * 24 + 2 * e) * 3;
      positions.set(corner(lo, hi, i), o);
      positions.set(corner(lo, hi, j), o + 3);
      for (let v = 0; v < 2; v++) rgb.set([colours[b].r, colours[b].g, colours[b].b], o + 3 * v);
    });
  });
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute("position", new THREE.BufferAttribute(positions, 3));
  geometry.setAttribute("color", new THREE.BufferAttribute(rgb, 3));
  return new THREE.LineSegments(geometry, material);
}

export function meshLayer(gltf) {
  const group = new THREE.Group();
  gltf.scene.traverse((node) => {
    if (!node.isMesh) return;
    node.geometry.computeVertexNormals();
    node.material = new THREE.MeshStandardMaterial({ color: 0xc8c0b0, roughness: 0.85, side: THREE.DoubleSide,
                                                     polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1 });
  });
  group.add(gltf.scene);
  return group;
}

// The volume's 12 edges (corner bits: 1 right, 2 up, 4 far) and the window's outline.
export function volumeLayer(area, colour = 0xff8c00) {
  const group = new THREE.Group();
  const positions = [];
  for (let i = 0; i < 8; i++)
    for (const bit of [1, 2, 4]) if (!(i & bit)) positions.push(...area.corners[i], ...area.corners[i | bit]);
  const edges = new THREE.BufferGeometry();
  edges.setAttribute("position", new THREE.Float32BufferAttribute(positions, 3));
  group.add(new THREE.LineSegments(edges, new THREE.LineBasicMaterial({ color: colour })));
  const outline = new THREE.BufferGeometry();
  outline.setAttribute("position", new THREE.Float32BufferAttribute(area.window.flat(), 3));
  group.add(new THREE.LineLoop(outline, new THREE.LineBasicMaterial({ color: colour === 0xff8c00 ? 0xffe066 : colour })));
  return group;
}

// Where the heat map is drawn: a plane area's window, or a point area's far face (its near face,
// the window, is often too small to read); counter-clockwise from (-w, -h) as the grid's rows.
export function heatFace(area) {
  const c = area.corners;
  return area.kind === "point" ? [c[4], c[5], c[7], c[6]] : area.window;
}

// The per-ray cost on the window: a bins x bins texture on the heat face (empty cells clear).
export function heatLayer(area, grid, bins, scale) {
  const pixels = new Uint8Array(bins * bins * 4);
  const colour = new THREE.Color();
  grid.forEach((value, i) => {
    if (value === null) return;
    ramp(scale.of(value), colour);
    pixels.set([colour.r * 255, colour.g * 255, colour.b * 255, 200], 4 * i);
  });
  const texture = new THREE.DataTexture(pixels, bins, bins, THREE.RGBAFormat);
  texture.colorSpace = THREE.SRGBColorSpace;
  texture.magFilter = THREE.NearestFilter;
  texture.needsUpdate = true;
  const geometry = new THREE.BufferGeometry();
  const w = heatFace(area);
  geometry.setAttribute("position", new THREE.Float32BufferAttribute([...w[0], ...w[1], ...w[2], ...w[0], ...w[2], ...w[3]], 3));
  geometry.setAttribute("uv", new THREE.Float32BufferAttribute([0, 0, 1, 0, 1, 1, 0, 0, 1, 1, 0, 1], 2));
  const material = new THREE.MeshBasicMaterial({ map: texture, transparent: true, side: THREE.DoubleSide, depthWrite: false });
  return new THREE.Mesh(geometry, material);
}

// Index cells as wireframe boxes coloured by how many areas they list (cells listing none hidden).
export function cellsLayer(table) {
  const boxes = [], colours = [];
  for (let r = 0; r < table.rows; r++) {
    const listed = table.get(r, "listed");
    if (listed < 1) continue;
    boxes.push([[table.get(r, "lo_x"), table.get(r, "lo_y"), table.get(r, "lo_z")],
                [table.get(r, "hi_x"), table.get(r, "hi_y"), table.get(r, "hi_z")]]);
    colours.push(countColour(listed));
  }
  const lines = boxEdges(boxes, colours, new THREE.LineBasicMaterial({ vertexColors: true, transparent: true, opacity: 0.35 }));
  lines.userData.count = boxes.length;
  return lines;
}

// The nodes of one level as translucent boxes (an InstancedMesh, for picking) with their edges.
export function boxesLayer(table, first, last, colourOf) {
  const count = last - first;
  const group = new THREE.Group();
  const solid = new THREE.InstancedMesh(new THREE.BoxGeometry(1, 1, 1),
    new THREE.MeshBasicMaterial({ transparent: true, opacity: 0.12, depthWrite: false, side: THREE.DoubleSide }), Math.max(count, 1));
  const m = new THREE.Matrix4(), boxes = [], colours = [];
  for (let i = 0; i < count; i++) {
    const r = first + i;
    const lo = [table.get(r, "lo_x"), table.get(r, "lo_y"), table.get(r, "lo_z")];
    const hi = [table.get(r, "hi_x"), table.get(r, "hi_y"), table.get(r, "hi_z")];
    const size = hi.map((h, k) => Math.max(h - lo[k], 1e-6));
    m.makeScale(...size).setPosition((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2);
    solid.setMatrixAt(i, m);
    const colour = colourOf(r);
    solid.setColorAt(i, colour);
    boxes.push([lo, hi]);
    colours.push(colour);
  }
  solid.count = count;
  solid.userData.first = first;
  group.add(solid);
  group.add(boxEdges(boxes, colours, new THREE.LineBasicMaterial({ vertexColors: true, transparent: true, opacity: 0.8 })));
  group.userData = { count, solid };
  return group;
}

// A node (white) and its two children (red, pink) as bright outlines: colours the ray and box
// ramp (viridis: purple, blue, green, yellow) never takes.
export const PICKED_COLOURS = ["#ffffff", "#ff3030", "#ff66cc"];

export function pickedLayer(table, row) {
  const group = new THREE.Group();
  const colours = PICKED_COLOURS.map((c) => new THREE.Color(c));
  const rows = [row, table.get(row, "left"), table.get(row, "right")];
  rows.forEach((r, k) => {
    if (r < 0) return;
    const box = new THREE.Box3(new THREE.Vector3(table.get(r, "lo_x"), table.get(r, "lo_y"), table.get(r, "lo_z")),
                               new THREE.Vector3(table.get(r, "hi_x"), table.get(r, "hi_y"), table.get(r, "hi_z")));
    group.add(new THREE.Box3Helper(box, colours[k]));
  });
  return group;
}

// Ray segments coloured by cost: resolved locally solid, fallen back to the global BVH dashed.
export function raysLayer(table, costColumn, scale, local) {
  const positions = [], rgb = [];
  const colour = new THREE.Color();
  for (let r = 0; r < table.rows; r++) {
    if ((table.get(r, "local") > 0.5) !== local) continue;
    positions.push(table.get(r, "x0"), table.get(r, "y0"), table.get(r, "z0"), table.get(r, "x1"), table.get(r, "y1"), table.get(r, "z1"));
    ramp(scale.of(table.get(r, costColumn)), colour);
    rgb.push(colour.r, colour.g, colour.b, colour.r, colour.g, colour.b);
  }
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute("position", new THREE.Float32BufferAttribute(positions, 3));
  geometry.setAttribute("color", new THREE.Float32BufferAttribute(rgb, 3));
  const material = local
    ? new THREE.LineBasicMaterial({ vertexColors: true, transparent: true, opacity: 0.7 })
    : new THREE.LineDashedMaterial({ vertexColors: true, dashSize: 0.02, gapSize: 0.02 });
  const lines = new THREE.LineSegments(geometry, material);
  if (!local) lines.computeLineDistances();
  lines.userData.count = positions.length / 6;
  return lines;
}
