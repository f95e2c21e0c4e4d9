// What users of 3D Slicer, ParaView and VolView expect, in the page:
// the panel at 1200 × 860 without scrolling and without cut-off text; a preset list picked from;
// the intensity window with CT presets; AO settings; PNG screenshots; the TF and camera kept over
// a reload; TF points by value; undo and redo; keyboard shortcuts; the AO strength as a number.
// Usage: node e2e_tools.mjs URL ARTIFACTS_DIR PRESET_LIST.json -> one JSON object on stdout
// (checked by test_viewer_e2e.py, which also reads the screenshots it saved).
import { join } from "node:path";
import { chromium } from "playwright-core";

const [url, artifacts, presetList] = process.argv.slice(2);
const ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
  "--disable-background-networking", "--disable-gpu-sandbox"];
const out = { errors: [], steps: {} };
const SIZE = 160;

const browser = await chromium.launch({ executablePath: process.env.DVAO_CHROMIUM || "/usr/bin/chromium", args: ARGS });
try {
  const page = await browser.newPage({ viewport: { width: 1200, height: 860 }, acceptDownloads: true });
  page.on("pageerror", (e) => out.errors.push(`pageerror: ${e.message}`));
  page.on("console", (m) => { if (m.type() === "error" && !m.text().includes("400")) out.errors.push(`console: ${m.text()}`); });
  await page.goto(`${url}?size=${SIZE}`);
  await page.evaluate(() => window.dvao.ready);
  const tf = () => page.evaluate(() => window.dvao.tf());
  const info = () => page.evaluate(() => window.dvao.state.info);

  // Every tab of the panel fits 1200 × 860 and no text is cut off.
  const layout = {};
  for (const tab of ["tf", "view", "volume", "settings"]) {
    await page.click(`#tab-${tab}`);
    layout[tab] = await page.evaluate(() => {
      const aside = document.querySelector("aside");
      const clipped = [...aside.querySelectorAll("p, span, label, h1, h2, small")].filter((e) => {
        if (e.offsetParent === null) return false; // not shown
        return e.scrollHeight > e.clientHeight + 1 || e.scrollWidth > e.clientWidth + 1;
      }).map((e) => `${e.id || e.tagName}: ${e.textContent.slice(0, 60)}`);
      const last = [...aside.querySelectorAll("section:not([hidden]) *")].filter((e) => e.offsetParent !== null)
        .reduce((m, e) => Math.max(m, e.getBoundingClientRect().bottom), 0);
      return { scroll: aside.scrollHeight, client: aside.clientHeight, bottom: last, height: innerHeight, clipped };
    });
  }
  out.steps.layout = layout;
  await page.click("#tab-tf");

  // A file holding many presets offers them; a colour map alone recolours the opacity.
  out.steps.accept = await page.getAttribute("#tf-import", "accept");
  await page.setInputFiles("#tf-import", presetList);
  await page.waitForFunction(() => !document.getElementById("tf-choice-row").hidden, null, { timeout: 20_000 });
  out.steps.choices = await page.evaluate(() => ({
    label: document.getElementById("tf-choice-label").textContent,
    options: [...document.getElementById("tf-choice").options].map((o) => [o.value, o.textContent]),
  }));
  await page.selectOption("#tf-choice", "Bone");
  await page.waitForFunction(() => window.dvao.tf().name === "Bone", null, { timeout: 20_000 });
  out.steps.bone = await tf();
  await page.selectOption("#tf-choice", "Cool");
  await page.waitForFunction(() => window.dvao.tf().color.length === 2 && window.dvao.tf().color[0][1] === 0, null, { timeout: 20_000 });
  out.steps.cool = await tf();

  // A point by value (data units), its opacity and its colour; undo and redo.
  const pt = await page.evaluate(() => window.dvao.editorPixel(...window.dvao.tf().opacity[1]));
  const box = await page.locator("#tf-editor").boundingBox();
  const canvasW = await page.evaluate(() => document.getElementById("tf-editor").width);
  const k = box.width / canvasW;
  await page.mouse.click(box.x + pt[0] * k, box.y + pt[1] * k);
  out.steps.selected = await page.evaluate(() => ({ label: document.getElementById("point-label").textContent,
    x: document.getElementById("point-x").value, a: document.getElementById("point-a").value,
    unit: document.getElementById("point-unit").textContent }));
  const beforeEdits = await tf();
  await page.fill("#point-x", "300");
  await page.dispatchEvent("#point-x", "change");
  await page.fill("#point-a", "0.3");
  await page.dispatchEvent("#point-a", "change");
  out.steps.typed = await tf();
  await page.evaluate(() => { const c = document.getElementById("point-color"); c.value = "#ff0000"; c.dispatchEvent(new Event("input")); });
  out.steps.coloured = await tf();
  await page.click("#undo");
  out.steps.undo1 = await tf();
  await page.focus("#tf-editor");
  await page.keyboard.press("Control+z");
  await page.keyboard.press("Control+z");
  out.steps.undo3 = await tf();
  out.steps.before_edits = beforeEdits;
  await page.keyboard.press("Control+Shift+z");
  out.steps.redo1 = await tf();
  await page.keyboard.press("Control+y");
  await page.keyboard.press("Control+y");
  out.steps.redo3 = await tf();

  // Shortcuts for the camera and AO; the AO strength as a number.
  await page.evaluate(() => window.dvao.setCamera({ azimuth: 77, zoom: 1.7 }));
  await page.keyboard.press("r");
  out.steps.reset = await page.evaluate(() => window.dvao.state.camera);
  const modeBefore = await page.evaluate(() => window.dvao.state.mode);
  await page.keyboard.press("a");
  const modeOff = await page.evaluate(() => window.dvao.state.mode);
  await page.keyboard.press("a");
  out.steps.ao_key = { before: modeBefore, off: modeOff, on: await page.evaluate(() => window.dvao.state.mode) };
  await page.fill("#ao-strength-value", "0.4");
  await page.dispatchEvent("#ao-strength-value", "change");
  const fromNumber = await page.evaluate(() => ({ s: window.dvao.state.settings.aoStrength, range: document.getElementById("ao-strength").value }));
  await page.fill("#ao-strength", "0.7");
  await page.dispatchEvent("#ao-strength", "input");
  out.steps.strength = { fromNumber, fromRange: await page.evaluate(() => ({ s: window.dvao.state.settings.aoStrength,
    number: document.getElementById("ao-strength-value").value })) };
  await page.evaluate(() => window.dvao.setSettings({ aoStrength: 1 }));

  // The intensity window; the TF keeps its data values, so the picture stays.
  await page.evaluate(() => window.dvao.setSettings({ jitter: false }));
  await page.keyboard.press("a"); // AO off: the picture is the TF's alone
  // Opacity from 200 HU to 600 HU (x 0.6 … 0.8 of the min-max window −1000 … 1000).
  await page.evaluate(() => window.dvao.setTF({ name: "ramp", opacity: [[0, 0], [0.6, 0], [0.8, 0.8], [1, 0.8]], color: [] }));
  await page.waitForTimeout(300);
  const beforeWindow = { tf: await tf(), info: await info(),
    pixels: await page.evaluate(() => { window.dvao.renderNow(); return window.dvao.readPixels(); }) };
  await page.click("#tab-volume");
  out.steps.window_presets = await page.evaluate(() => [...document.getElementById("window-preset").options].map((o) => o.value));
  await page.selectOption("#window-preset", "CT bone");
  await page.waitForFunction(() => window.dvao.state.info.window !== null && window.dvao.state.viewRestored, null, { timeout: 60_000 });
  await page.waitForTimeout(300);
  const afterWindow = { tf: await tf(), info: await info(),
    pixels: await page.evaluate(() => { window.dvao.renderNow(); return window.dvao.readPixels(); }) };
  let diff = 0;
  for (let i = 0; i < afterWindow.pixels.length; i++) diff += Math.abs(afterWindow.pixels[i] - beforeWindow.pixels[i]);
  out.steps.window = {
    before: { tf: beforeWindow.tf, norm: beforeWindow.info.normalization },
    after: { tf: afterWindow.tf, norm: afterWindow.info.normalization, window: afterWindow.info.window },
    fields: await page.evaluate(() => ({ level: document.getElementById("window-level").value, width: document.getElementById("window-width").value })),
    axis: await page.evaluate(() => window.dvao.editorAxes().x.map((t) => t.label)),
    mean_pixel_diff: diff / afterWindow.pixels.length / 255,
    mean_pixel: beforeWindow.pixels.reduce((s, p) => s + p, 0) / beforeWindow.pixels.length / 255,
  };
  await page.fill("#window-level", "0");
  await page.fill("#window-width", "-5");
  await page.click("#window-apply");
  await page.waitForFunction(() => !document.getElementById("error").hidden, null, { timeout: 10_000 });
  out.steps.bad_window = { error: await page.textContent("#error"), window: (await info()).window };
  await page.click("#error");

  // The AO grid and the ground truth's rays from the page; the next AO is on that grid.
  await page.click("#tab-settings");
  out.steps.grid_options = await page.evaluate(() => [...document.getElementById("set-ao-grid").options].map((o) => Number(o.value)));
  await page.selectOption("#set-ao-grid", "32");
  await page.selectOption("#set-gt-rays", "64");
  await page.click("#settings-apply");
  await page.waitForFunction(() => window.dvao.state.info.ao_grid === 32 && window.dvao.state.viewRestored, null, { timeout: 60_000 });
  await page.selectOption("#ao-mode", "mc"); // the ground truth of the new settings
  await page.waitForFunction(() => window.dvao.stats.events.some((e) => e.state === "done" && e.method === "mc" &&
    e.grid && e.grid.join("x") === "32x32x32"), null, { timeout: 120_000 });
  out.steps.settings = { info: await info(), note: await page.textContent("#ao-grid"),
    events: await page.evaluate(() => window.dvao.stats.events.filter((e) => e.state === "done" && e.method === "mc")) };

  // PNG screenshots at the canvas's size and at twice it.
  await page.evaluate(() => window.dvao.setSettings({ jitter: false }));
  await page.click("#tab-view");
  await page.waitForTimeout(300);
  out.steps.canvas_pixels = await page.evaluate(() => { window.dvao.renderNow(); return window.dvao.readPixels(); });
  for (const size of [SIZE, 2 * SIZE]) {
    await page.fill("#shot-size", String(size));
    const [download] = await Promise.all([page.waitForEvent("download"), page.click("#screenshot")]);
    const path = join(artifacts, `tools-shot-${size}.png`);
    await download.saveAs(path);
    out.steps[`shot_${size}`] = { path, name: download.suggestedFilename() };
  }
  out.steps.canvas_after_shots = await page.evaluate(() => [document.getElementById("canvas").width, document.getElementById("canvas").height]);

  // The TF and camera are kept over a reload.
  await page.evaluate(() => window.dvao.setCamera({ azimuth: 123, elevation: -15, zoom: 1.9 }));
  const keptTF = { name: "kept", opacity: [[0, 0], [0.4, 0], [0.7, 0.55], [1, 0.9]], color: [[0, 1, 0.5, 0.2], [1, 1, 1, 1]] };
  await page.evaluate((t) => window.dvao.setTF(t), keptTF);
  await page.waitForTimeout(800);
  const kept = { tf: await tf(), camera: await page.evaluate(() => window.dvao.state.camera) };
  await page.reload();
  await page.evaluate(() => window.dvao.ready);
  out.steps.reload = { before: kept, after: { tf: await tf(), camera: await page.evaluate(() => window.dvao.state.camera) } };
  if (artifacts) await page.screenshot({ path: join(artifacts, "tools-page.png") });
} catch (e) {
  out.errors.push(`tools: ${e.message}`);
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + "\n");
