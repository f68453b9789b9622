// The viewer in headless Chromium (Debian's, driven by playwright-core): it opens on a run
// directory served by `bvhlab view`, draws the scene, follows the depth slider and the layer
// toggles, and leaves a screenshot in $BVHLAB_ARTEFACTS.
//   BVHLAB_RUN=out/quickstart BVHLAB=.venv/bin/bvhlab node --test viewer/tests/
import { spawn } from "node:child_process";
import { mkdtempSync, mkdirSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import { after, before, test } from "node:test";
import assert from "node:assert/strict";
import { chromium } from "playwright-core";

const RUN = process.env.BVHLAB_RUN ?? "out/quickstart";
const BVHLAB = process.env.BVHLAB ?? ".venv/bin/bvhlab";
const ARTEFACTS = process.env.BVHLAB_ARTEFACTS ?? "build/viewer-test";
const CHROMIUM = process.env.CHROMIUM ?? "/usr/bin/chromium";
const CASE = "suzanne-plane-parallel/pah_spfh";

let server, context, page, profile;

function startServer() {
  return new Promise((resolve, reject) => {
    const child = spawn(BVHLAB, ["--quiet", "view", RUN, "--no-browser", "--port", "0", "--case", CASE], { stdio: ["ignore", "pipe", "pipe"] });
    let out = "";
    const timer = setTimeout(() => reject(new Error(`bvhlab view printed no address in 30 s: ${out}`)), 30000);
    const read = (chunk) => {
      out += chunk;
      const m = out.match(/http:\/\/127\.0\.0\.1:\d+\/\S*/);
      if (m) { clearTimeout(timer); resolve({ child, url: m[0] }); }
    };
    child.stdout.on("data", read);
    child.stderr.on("data", read);
    child.on("exit", (code) => { clearTimeout(timer); reject(new Error(`bvhlab view exited with ${code}: ${out}`)); });
  });
}

before(async () => {
  server = await startServer();
  profile = mkdtempSync(path.join(tmpdir(), "bvhlab-chromium-"));
  context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    viewport: { width: 1400, height: 900 },
    args: ["--no-sandbox", "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--no-first-run", "--disable-quic", "--disable-default-apps", "--use-angle=swiftshader",
           "--enable-unsafe-swiftshader"],
  });
  page = context.pages()[0] ?? await context.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(e.message));
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  await page.goto(server.url);
  await page.waitForFunction(() => window.bvhlab !== undefined);
  await page.evaluate(() => window.bvhlab.ready);
  assert.deepEqual(errors, [], `page errors: ${errors.join("; ")}`);
});

after(async () => {
  await context?.close();
  server?.child.kill();
  if (profile) rmSync(profile, { recursive: true, force: true });
});

const state = () => page.evaluate(() => window.bvhlab.state());
const pixels = () => page.evaluate(() => window.bvhlab.drawnPixels());

async function setLayer(name, on) {
  const box = page.locator(`#layer-${name}`);
  if ((await box.isChecked()) !== on) await box.click();
}

test("opens the case asked for and draws the scene", async () => {
  const s = await state();
  assert.equal(s.case, CASE);
  assert.ok(s.rays > 0, "rays drawn");
  const drawn = await pixels();
  assert.ok(drawn > 2000, `only ${drawn} non-background pixels`);
  mkdirSync(ARTEFACTS, { recursive: true });
  await page.screenshot({ path: path.join(ARTEFACTS, "viewer.png") });
});

test("the depth slider changes the number of boxes drawn", async () => {
  const slider = page.locator("#depth");
  const counts = [];
  for (const depth of [0, 1, 3, 6]) {
    await slider.fill(String(depth));
    const s = await state();
    assert.equal(s.depth, depth);
    counts.push(s.boxes);
  }
  assert.equal(counts[0], 1, "one box at the root level");
  assert.equal(counts[1], 2);
  assert.ok(counts[2] > counts[1] && counts[3] > counts[2], `box counts ${counts}`);
});

test("the visibility layer draws the cells whose ray hits the mesh, with its legend", async () => {
  assert.equal((await state()).visibility, 0, "off by default");
  await setLayer("heat", false);
  const without = await pixels();
  await setLayer("visibility", true);
  const s = await state();
  assert.ok(s.visibility > 100, `${s.visibility} cells of the window see the mesh`);
  assert.ok(await pixels() > without, "the layer draws on the window");
  assert.match(await page.locator("#legend").innerText(), /visibility: first-hit depth/);
  await setLayer("visibility", false);
  await setLayer("heat", true);
  assert.doesNotMatch(await page.locator("#legend").innerText(), /visibility: first-hit depth/);
});

test("toggling a layer hides it", async () => {
  for (const name of ["volume", "others", "heat", "visibility", "cells", "boxes", "picked", "raysLocal", "raysFallback"]) await setLayer(name, false);
  await setLayer("mesh", true);
  const meshOnly = await pixels();
  assert.ok(meshOnly > 1000, `the mesh alone draws ${meshOnly} pixels`);
  await setLayer("mesh", false);
  assert.equal(await pixels(), 0, "nothing drawn with every layer off");
  assert.equal((await state()).layers.mesh, false);
  await setLayer("boxes", true);
  assert.ok((await state()).boxes > 0);
  const boxesOnly = await pixels();
  assert.ok(boxesOnly > 0, "boxes drawn");
  await setLayer("boxes", false);
  assert.equal((await state()).boxes, 0);
  assert.equal(await pixels(), 0, "boxes hidden");
  for (const name of ["mesh", "volume", "heat", "boxes", "picked", "raysLocal", "raysFallback"]) await setLayer(name, true);
});

test("the legend is in view, says what depth 0 shows, and the first camera frames the volume", async () => {
  const legend = await page.locator("#legend").boundingBox();
  assert.ok(legend && legend.y >= 0 && legend.x >= 0 && legend.y + legend.height <= 900 && legend.x + legend.width <= 1400,
            `legend at ${JSON.stringify(legend)} in a 1400x900 window`);
  await page.locator("#depth").fill("0");
  assert.match(await page.locator("#legend").innerText(), /depth 0 is the root alone/);
  await page.locator("#depth").fill("2");
  assert.match(await page.locator("#legend").innerText(), /boxes at depth 2 \(4\) by P/);
  const inset = await page.evaluate(() => {
    const canvas = document.getElementById("inset-map");
    const data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
    let drawn = 0;
    for (let i = 3; i < data.length; i += 4) if (data[i] > 0) drawn++;
    return drawn;
  });
  assert.ok(inset > 50, `the heat-map inset draws ${inset} cells`);
  for (const id of await page.locator("#case option").evaluateAll((os) => os.map((o) => o.value))) {
    await page.selectOption("#case", id);
    await page.waitForFunction((want) => window.bvhlab.state().shown === want, id);
    assert.equal(await page.evaluate(() => window.bvhlab.cornersInView()), 8, `${id}: every corner of the volume in view`);
  }
  await page.selectOption("#case", CASE);
  await page.waitForFunction((want) => window.bvhlab.state().shown === want, CASE);
});

test("switches case and BVH, and picks a node with its children", async () => {
  await page.selectOption("#case", "suzanne-point-oblique/sah_lsph");
  await page.waitForFunction(() => window.bvhlab.state().case === "suzanne-point-oblique/sah_lsph");
  await page.selectOption("#bvh", "1");
  await page.waitForFunction(() => window.bvhlab.state().bvh === "global");
  await page.locator("#depth").fill("0");
  await page.locator("#to-left").click();
  const s = await state();
  assert.equal(s.depth, 1);
  assert.equal(s.picked, 1);
  const info = await page.locator("#picked-info").innerText();
  assert.match(info, /triangles/);
  await page.screenshot({ path: path.join(ARTEFACTS, "viewer-global.png") });
});
