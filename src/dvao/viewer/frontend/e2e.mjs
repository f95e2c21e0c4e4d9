// End-to-end run of the viewer in headless Chromium (software WebGL2 via SwiftShader).
// Usage: node e2e.mjs URL ARTIFACTS_DIR COMPARE_TF_JSON  -> one JSON object on stdout.
// Driven by tests/viewer/test_viewer_e2e.py, which starts the server and checks the numbers.
import { mkdirSync, writeFileSync } from "node:fs";
import { join } from "node:path";
import { chromium } from "playwright-core";

const [url, artifacts, compareTF] = process.argv.slice(2);
mkdirSync(artifacts, { recursive: true });
const ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
  "--disable-background-networking", "--disable-gpu-sandbox"];
const AO_TIMEOUT = 90_000;
const FAST = process.env.DVAO_E2E_FAST || "lao"; // the quick AO method (LAO; the ground truth where LAO is missing)
const out = { errors: [], steps: {} };
let errorsBefore = Infinity; // index of the first error of the server-gone step
const t0 = Date.now();
const log = (m) => process.stderr.write(`[e2e ${((Date.now() - t0) / 1000).toFixed(1)} s] ${m}\n`);

const browser = await chromium.launch({ executablePath: process.env.DVAO_CHROMIUM || "/usr/bin/chromium", args: ARGS });
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 800 } });
  page.on("pageerror", (e) => out.errors.push(`pageerror: ${e.message}`));
  page.on("console", (m) => { if (m.type() === "error") out.errors.push(`console: ${m.text()}`); });
  await page.goto(`${url}?size=256`);
  await page.evaluate(() => window.dvao.ready);
  const pixels = async () => page.evaluate(() => { window.dvao.renderNow(); return window.dvao.readPixels(); });
  const meanDiff = (a, b) => { let s = 0; for (let i = 0; i < a.length; i++) s += Math.abs(a[i] - b[i]); return s / a.length; };
  const shot = (name) => page.screenshot({ path: join(artifacts, `${name}.png`) });
  const uploads = () => page.evaluate(() => window.dvao.stats.aoUploads);
  // Wait until `method` has answered the latest edit and its AO is on screen, with no newer edit
  // for 0.4 s (a drag sends several throttled edits). Events, not the last upload, decide: LAO
  // mode sends the ground truth right after LAO, which may replace it within one poll.
  const doneFor = (m) => page.evaluate((m) => {
    const d = window.dvao;
    const e = [...d.stats.events].reverse().find((x) => x.state === "done" && x.method === m && x.job === d.state.job);
    return e && d.stats.lastAO && d.stats.lastAO.job === e.job ? { seq: e.seq, job: e.job, method: e.method, seconds: e.seconds } : null;
  }, m);
  const waitAO = async (before, method) => {
    for (;;) {
      await page.waitForFunction(([n, m]) => {
        const d = window.dvao;
        return d.stats.aoUploads > n && d.stats.lastAO && d.stats.lastAO.job === d.state.job
          && d.stats.events.some((e) => e.state === "done" && e.method === m && e.job === d.state.job);
      }, [before, method], { timeout: AO_TIMEOUT, polling: 50 });
      const first = await doneFor(method);
      await new Promise((r) => setTimeout(r, 400));
      const again = await doneFor(method);
      if (first && again && again.job === first.job) return { ...(await page.evaluate(() => window.dvao.stats.lastAO)), ...first };
    }
  };
  const status = () => page.textContent("#ao-status");


  const p0 = await pixels();
  await shot("01-initial");
  log("loaded");
  // First use: a hidden row stays hidden; numbers are for people; export has a row of its own.
  out.steps.first_use = await page.evaluate(() => ({
    open_row_display: getComputedStyle(document.getElementById("open-path-row")).display,
    volume_info: document.getElementById("volume-info").textContent,
    export_row_has_import: !!document.querySelector("#export-row #tf-import"),
    export_label: document.querySelector("#export-row label")?.textContent ?? "",
  }));

  // The TF editor's axes: x ticks in the volume's data units (TF x = 0 … 1 ↔ low … high), y
  // opacity 0 … 1, and their labels drawn (text-coloured pixels under the colour bar and left
  // of the plot).
  out.steps.tf_axes = await page.evaluate(async () => {
    const d = window.dvao;
    const info = await (await fetch("/api/info")).json();
    const cv = document.getElementById("tf-editor");
    const img = cv.getContext("2d").getImageData(0, 0, cv.width, cv.height);
    const [left, bottom] = d.editorPixel(0, 0);
    const [, top] = d.editorPixel(0, 1);
    const inked = (x0, x1, y0, y1) => { // pixels brighter than the background (#1b1d22)
      let n = 0;
      for (let y = Math.max(0, Math.floor(y0)); y < Math.min(cv.height, y1); y++) {
        for (let x = Math.max(0, Math.floor(x0)); x < Math.min(cv.width, x1); x++) {
          const i = 4 * (y * cv.width + x);
          if (img.data[i] + img.data[i + 1] + img.data[i + 2] > 3 * 80) n++;
        }
      }
      return n;
    };
    return { ...d.editorAxes(), normalization: info.normalization, data_unit: info.data_unit,
      x_label_ink: inked(0, cv.width, bottom + 4 + 14 + 3, cv.height),
      y_label_ink: inked(0, left - 4, top - 6, bottom + 6) };
  });
  log(`tf axes ${out.steps.tf_axes.x.map((t) => t.label).join(" ")} ${out.steps.tf_axes.xTitle}`);

  // Edit the TF with the mouse: add a high-opacity point in the middle of the editor.
  const editor = await page.$("#tf-editor");
  // The panel's layout shifts as status lines change: measure the editor before every gesture.
  const at = async (x, a) => {
    const box = await editor.boundingBox();
    const [px, py] = await page.evaluate(([x, a]) => window.dvao.editorPixel(x, a), [x, a]);
    return [box.x + px, box.y + py];
  };
  const click = async (x, a, options) => {
    const [px, py] = await at(x, a);
    await page.mouse.click(px, py, options);
  };
  const before = (await page.evaluate(() => window.dvao.tf())).opacity.length;
  await click(0.55, 0.95);
  const p1 = await pixels();
  out.steps.tf_edit = { points_before: before, points_after: (await page.evaluate(() => window.dvao.tf())).opacity.length,
    canvas_change: meanDiff(p0, p1) };
  await shot("02-tf-edited");

  // LAO: the first AO arrives, the picture darkens in creases.
  let n = await uploads();
  await page.selectOption("#ao-mode", FAST);
  const lao1 = await waitAO(n, FAST);
  const p2 = await pixels();
  out.steps.lao = { ...lao1, canvas_change: meanDiff(p1, p2), status: await status() };
  await shot("03-lao");
  log(`lao ${JSON.stringify(lao1)}`);

  // Another TF edit (drag the new point down): AO is recomputed for it.
  n = await uploads();
  const [px, py] = await at(0.55, 0.95);
  await page.mouse.move(px, py);
  await page.mouse.down();
  await page.mouse.move(px + 10, py + 40, { steps: 5 });
  await page.mouse.up();
  const lao2 = await waitAO(n, FAST);
  out.steps.lao_after_edit = { ...lao2, canvas_change: meanDiff(p2, await pixels()) };
  log(`lao again ${JSON.stringify(lao2)}`);

  // Right click deletes the point again.
  const count = (await page.evaluate(() => window.dvao.tf())).opacity.length;
  const moved = (await page.evaluate(() => window.dvao.tf())).opacity.find((p) => p[0] > 0.55 && p[0] < 0.62);
  if (moved) await click(moved[0], moved[1], { button: "right" });
  out.steps.delete = { before: count, after: (await page.evaluate(() => window.dvao.tf())).opacity.length };

  // Ground truth mode.
  n = await uploads();
  await page.selectOption("#ao-mode", "mc");
  const gt = await waitAO(n, "mc");
  out.steps.ground_truth = { ...gt, status: await status() };
  await shot("04-ground-truth");
  log(`gt ${JSON.stringify(gt)}`);

  // AO-only view and clipping plane change the picture.
  const p3 = await pixels();
  await page.check("#ao-only");
  const p4 = await pixels();
  await shot("05-ao-only");
  await page.uncheck("#ao-only");
  await page.click("#tab-view"); // the rendering controls' tab
  await page.check("#clip");
  await page.fill("#clip-offset", "0.2");
  await page.dispatchEvent("#clip-offset", "input");
  const p5 = await pixels();
  await shot("06-clipped");
  await page.uncheck("#clip");
  await page.click("#tab-tf");
  out.steps.views = { ao_only_change: meanDiff(p3, p4), clip_change: meanDiff(p3, p5) };

  // DVAO: answers with a model, or says that none is installed; the ground truth follows.
  await page.selectOption("#ao-mode", "dvao");
  await page.waitForFunction(() => /DVAO( AO:|:)/.test(document.querySelector("#ao-status").textContent), null, { timeout: AO_TIMEOUT });
  out.steps.dvao = { status: await status() };
  // The server goes away (every API request fails at the network level): the page says so.
  errorsBefore = out.errors.length;
  await page.route("**/api/**", (r) => r.abort("connectionrefused"));
  await page.click("#random-tf");
  await page.waitForFunction(() => !document.getElementById("error").hidden, null, { timeout: 10_000 });
  out.steps.server_gone = { error: await page.textContent("#error") };
  await page.unroute("**/api/**");
  log(`dvao ${out.steps.dvao.status}`);

  // The comparison image: a fixed TF, LAO, no jitter, 256 x 256, default camera and shading.
  // No ground truth behind it: the AO must stay the one the comparison renders with.
  await page.uncheck("#ao-refine");
  n = await uploads();
  await page.selectOption("#ao-mode", FAST);
  await page.evaluate((tf) => window.dvao.setTF(tf), JSON.parse(compareTF));
  const cmp = await waitAO(n, FAST);
  await page.evaluate(() => window.dvao.setSettings({ jitter: false }));
  const pc = await pixels();
  out.compare = { seq: cmp.seq, camera: await page.evaluate(() => window.dvao.state.camera),
    settings: await page.evaluate(() => window.dvao.state.settings), width: 256, height: 256 };
  writeFileSync(join(artifacts, "compare-browser.rgba"), Buffer.from(pc));
  await shot("07-compare");
  // A second view: orthographic from below, shading off, half AO strength.
  await page.evaluate(() => {
    window.dvao.setCamera({ azimuth: 120, elevation: -30, zoom: 1.0, projection: "orthographic" });
    window.dvao.setSettings({ shading: false, aoStrength: 0.5 });
  });
  writeFileSync(join(artifacts, "compare2-browser.rgba"), Buffer.from(await pixels()));
  out.compare2 = { seq: await page.evaluate(() => window.dvao.stats.lastAO.seq),
    camera: await page.evaluate(() => window.dvao.state.camera),
    settings: await page.evaluate(() => window.dvao.state.settings) };
  await shot("08-compare2");

  // Frame time at 512 x 512 in software WebGL (median of 5 after 1 warm-up).
  const big = await browser.newPage({ viewport: { width: 1100, height: 800 } });
  await big.goto(`${url}?size=512`);
  await big.evaluate(() => window.dvao.ready);
  const times = await big.evaluate(() => { window.dvao.renderNow(); return [0, 1, 2, 3, 4].map(() => window.dvao.renderNow()); });
  times.sort((a, b) => a - b);
  out.frame_ms_512 = { median: times[2], min: times[0], max: times[4], renderer: await big.evaluate(() => {
    const gl = window.dvao.renderer.gl; const ext = gl.getExtension("WEBGL_debug_renderer_info");
    return gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER); }) };
  await big.close();
  log(`frame 512: ${JSON.stringify(out.frame_ms_512)}`);
} catch (e) {
  out.errors.push(`e2e: ${e.stack || e}`);
} finally {
  await browser.close();
}
// The browser logs each request refused in the server-gone step, possibly late (a long poll in
// flight): those are that step's doing and are dropped once the browser is closed; any other
// error, and any before the step, stays.
out.errors = [...out.errors.slice(0, errorsBefore),
  ...out.errors.slice(errorsBefore).filter((m) => !m.includes("ERR_CONNECTION_REFUSED"))];
process.stdout.write(JSON.stringify(out) + "\n");
