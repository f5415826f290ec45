// Lichtblick (its web build, see README.md here) opens a recording or the live view with the
// project's layout, in Debian's Chromium; the picture is taken after a seek (a recording) or a
// wait (the live view).
//
//   node screenshot.mjs --app DIR --layout LAYOUT.json --out PNG (--file RUN.mcap [--seek F] | --live ws://HOST:PORT)
import http from "node:http";
import { createReadStream, statSync } from "node:fs";
import { readFile } from "node:fs/promises";
import path from "node:path";
import { parseArgs } from "node:util";
import { chromium } from "playwright-core";

const { values: a } = parseArgs({
  options: {
    app: { type: "string" }, layout: { type: "string" }, out: { type: "string" }, file: { type: "string" },
    live: { type: "string" }, seek: { type: "string", default: "0.75" }, wait: { type: "string", default: "25" },
    port: { type: "string", default: "8780" }, chromium: { type: "string", default: "/usr/bin/chromium" },
  },
});
if (!a.app || !a.layout || !a.out || !(a.file || a.live)) {
  console.error("usage: node screenshot.mjs --app DIR --layout LAYOUT.json --out PNG (--file RUN.mcap [--seek F] | --live ws://HOST:PORT)");
  process.exit(2);
}

// The app's files, and the recording at /run.mcap with byte ranges (Lichtblick's remote-file
// source reads the file's summary and then its chunks by range).
const types = { ".html": "text/html", ".js": "text/javascript", ".wasm": "application/wasm", ".png": "image/png", ".svg": "image/svg+xml", ".json": "application/json", ".css": "text/css" };
const server = http.createServer((req, res) => {
  let url;
  try {
    url = decodeURIComponent(req.url.split("?")[0]);
  } catch {
    res.writeHead(400);
    return res.end();
  }
  let p = url === "/run.mcap" && a.file ? a.file : path.join(a.app, path.normalize(url === "/" ? "index.html" : url));
  let st;
  try {
    st = statSync(p);
    if (st.isDirectory()) throw new Error("a directory");
  } catch {
    p = path.join(a.app, "index.html");
    st = statSync(p);
  }
  const headers = { "Content-Type": types[path.extname(p)] ?? "application/octet-stream", "Accept-Ranges": "bytes", "Access-Control-Allow-Origin": "*" };
  const range = req.headers.range && /bytes=(\d+)-(\d*)/.exec(req.headers.range);
  if (range) {
    const start = Number(range[1]);
    const end = range[2] ? Math.min(Number(range[2]), st.size - 1) : st.size - 1;
    res.writeHead(206, { ...headers, "Content-Range": `bytes ${start}-${end}/${st.size}`, "Content-Length": end - start + 1 });
    createReadStream(p, { start, end }).pipe(res);
  } else {
    res.writeHead(200, { ...headers, "Content-Length": st.size });
    if (req.method === "HEAD") return res.end();
    createReadStream(p).pipe(res);
  }
});
await new Promise((ok) => server.listen(Number(a.port), "127.0.0.1", ok));
const base = `http://127.0.0.1:${a.port}/`;
const source = a.file
  ? `?ds=remote-file&ds.url=${encodeURIComponent(base + "run.mcap")}`
  : `?ds=foxglove-websocket&ds.url=${encodeURIComponent(a.live)}`;

const browser = await chromium.launch({ executablePath: a.chromium, args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"] });
try {
  const page = await browser.newPage({ viewport: { width: 1600, height: 1000 } });
  page.on("pageerror", (e) => console.log("page error:", String(e).slice(0, 300)));
  // "Import from file" asks the File System Access API, which no automation answers: it is
  // handed the layout instead.
  const layoutText = await readFile(a.layout, "utf8");
  await page.addInitScript(([text, name]) => {
    window.showOpenFilePicker = async () => [{ kind: "file", name, getFile: async () => new File([text], name, { type: "application/json" }) }];
  }, [layoutText, path.basename(a.layout)]);
  await page.goto(base + source);
  await page.waitForTimeout(8000);
  await page.getByText("Layouts", { exact: true }).click();
  await page.waitForTimeout(1000);
  await page.getByText("Import from file").click();
  await page.waitForTimeout(3000);
  await page.getByRole("button", { name: "Hide left sidebar" }).click();
  await page.waitForTimeout(1000);
  if (a.file) {
    // The timeline is the bar above the playback controls, the full width of the window.
    await page.mouse.click(10 + 1580 * Number(a.seek), 944);
  }
  await page.waitForTimeout(Number(a.wait) * 1000);
  await page.screenshot({ path: a.out });
  console.log(`wrote ${a.out}`);
} finally {
  await browser.close();
  server.close();
}
