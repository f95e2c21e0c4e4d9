// Browser side of `python -m dvao.bench.viewer`: frame time at SIZE x SIZE and, per AO method,
// the time from a TF edit until its AO texture is uploaded (window.dvao.stats.lastAO.latencyMs).
// Usage: node bench.mjs URL SIZE METHODS(comma list) REPEATS  -> one JSON object on stdout.
import { chromium } from "playwright-core";

const [url, size, methods, repeats] = process.argv.slice(2);
const ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
  "--disable-background-networking", "--disable-gpu-sandbox"];
const browser = await chromium.launch({ executablePath: process.env.DVAO_CHROMIUM || "/usr/bin/chromium", args: ARGS });
const out = { frame_ms: [], ao: {} };
try {
  const page = await browser.newPage({ viewport: { width: 1200, height: 900 } });
  await page.goto(`${url}?size=${size}`);
  await page.evaluate(() => window.dvao.ready);
  out.renderer = await page.evaluate(() => (() => { const gl = window.dvao.renderer.gl; const ext = gl.getExtension("WEBGL_debug_renderer_info");
    return gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER); })());
  await page.evaluate(() => window.dvao.renderNow()); // warm-up
  for (let i = 0; i < 7; i++) out.frame_ms.push(await page.evaluate(() => window.dvao.renderNow()));
  const base = await page.evaluate(() => window.dvao.tf());
  for (const method of methods.split(",")) {
    await page.selectOption("#ao-mode", method);
    await page.uncheck("#ao-refine");
    const runs = [];
    for (let r = 0; r <= Number(repeats); r++) { // run 0 is the warm-up
      const n = await page.evaluate(() => window.dvao.stats.aoUploads);
      const tf = { ...base, opacity: base.opacity.map(([x, a]) => [x, Math.min(1, a * (0.9 + 0.02 * r))]) };
      await page.evaluate((tf) => window.dvao.setTF(tf), tf);
      await page.waitForFunction(([n, m]) => window.dvao.stats.aoUploads > n && window.dvao.stats.lastAO.method === m,
        [n, method], { timeout: 300_000, polling: 20 });
      if (r > 0) runs.push(await page.evaluate(() => window.dvao.stats.lastAO));
    }
    out.ao[method] = runs;
  }
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + "\n");
