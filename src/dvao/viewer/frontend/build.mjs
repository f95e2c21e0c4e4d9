// Builds the viewer bundle into ../static (committed, so the Python package works without node).
// `node build.mjs --out DIR` builds elsewhere (the test that the committed bundle is current);
// `node build.mjs --tests` bundles test/*.test.ts into test-build/ for `node --test`.
import { build } from "esbuild";
import { copyFileSync, mkdirSync, readdirSync, rmSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const common = { bundle: true, loader: { ".glsl": "text" }, logLevel: "warning", target: "es2020" };

if (process.argv.includes("--tests")) {
  const out = join(here, "test-build");
  rmSync(out, { recursive: true, force: true });
  const entries = readdirSync(join(here, "test")).filter((f) => f.endsWith(".test.ts")).map((f) => join(here, "test", f));
  await build({ ...common, entryPoints: entries, outdir: out, platform: "node", format: "esm", outExtension: { ".js": ".mjs" } });
} else {
  const i = process.argv.indexOf("--out"); // default: the committed bundle in ../static
  const out = i > 0 ? process.argv[i + 1] : join(here, "..", "static");
  mkdirSync(out, { recursive: true });
  await build({ ...common, entryPoints: [join(here, "src", "main.ts")], outfile: join(out, "viewer.js"),
    format: "iife", minify: true, sourcemap: false, legalComments: "none" });
  for (const f of ["index.html", "style.css"]) copyFileSync(join(here, f), join(out, f));
}
