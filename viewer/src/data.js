// The run's viewer data (written by `bvhlab run` into <out>/viewer/, served under data/):
// manifest.json and little-endian float32 tables whose columns the manifest lists.

const cache = new Map();

export async function loadManifest(base = "data/") {
  const response = await fetch(`${base}manifest.json`);
  if (!response.ok) throw new Error(`${base}manifest.json: ${response.status} ${response.statusText}`);
  const manifest = await response.json();
  if (manifest.format !== 1) throw new Error(`viewer data format ${manifest.format} is not supported (expected 1)`);
  manifest.base = base;
  return manifest;
}

// A table as { rows, columns, get(row, name) , column(name) }.
export async function loadTable(manifest, kind, file) {
  const url = manifest.base + file;
  if (!cache.has(url)) {
    cache.set(url, fetch(url).then(async (response) => {
      if (!response.ok) throw new Error(`${url}: ${response.status} ${response.statusText}`);
      return new Float32Array(await response.arrayBuffer());
    }));
  }
  const data = await cache.get(url);
  const columns = manifest.columns[kind];
  const width = columns.length;
  if (data.length % width !== 0) throw new Error(`${url}: ${data.length} floats is not a whole number of ${width}-column rows`);
  const index = Object.fromEntries(columns.map((c, i) => [c, i]));
  return {
    data,
    width,
    rows: data.length / width,
    get: (row, name) => data[row * width + index[name]],
  };
}
