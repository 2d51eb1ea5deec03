// node load_three.mjs FILE.glb [CHROMIUM] -> JSON on stdout: what three.js's GLTFLoader, in a
// headless Chromium, made of the file (meshes, morph target names and influences, materials,
// textures) and a small WebGL render of it at its default weights and with one shape at 1.
// Chromium: the second argument, else $CHROMIUM, else Debian's chromium-headless-shell.
import { readFile } from "node:fs/promises";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const here = path.dirname(fileURLToPath(import.meta.url));
const glb = path.resolve(process.argv[2]);
const executablePath = process.argv[3] || process.env.CHROMIUM || "/usr/bin/chromium-headless-shell";
const origin = "http://faceedit.test";

const page_html = `<!doctype html><html><head><script type="importmap">
{"imports": {"three": "/three/build/three.module.js", "three/addons/": "/three/examples/jsm/"}}
</script></head><body><canvas id="c" width="256" height="256"></canvas></body></html>`;

const types = { ".js": "text/javascript", ".mjs": "text/javascript", ".glb": "model/gltf-binary" };

const browser = await chromium.launch({
  executablePath,
  args: ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"],
});
try {
  const page = await browser.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  await page.route(`${origin}/**`, async (route) => {
    const url = new URL(route.request().url());
    if (url.pathname === "/index.html") return route.fulfill({ body: page_html, contentType: "text/html" });
    if (url.pathname === "/face.glb") return route.fulfill({ body: await readFile(glb), contentType: types[".glb"] });
    const file = path.join(here, "node_modules", path.normalize(url.pathname));
    if (!file.startsWith(path.join(here, "node_modules"))) return route.fulfill({ status: 403 });
    try {
      return route.fulfill({ body: await readFile(file), contentType: types[path.extname(file)] || "application/octet-stream" });
    } catch {
      return route.fulfill({ status: 404 });
    }
  });
  await page.goto(`${origin}/index.html`);
  const result = await page.evaluate(async () => {
    const THREE = await import("three");
    const { GLTFLoader } = await import("three/addons/loaders/GLTFLoader.js");
    const gltf = await new GLTFLoader().loadAsync("/face.glb");
    const meshes = [];
    gltf.scene.traverse((o) => {
      if (!o.isMesh) return;
      const mat = o.material;
      const map = mat.map;
      meshes.push({
        name: o.name,
        vertices: o.geometry.attributes.position.count,
        attributes: Object.keys(o.geometry.attributes).sort(),
        morphTargetDictionary: o.morphTargetDictionary || null,
        morphTargetInfluences: o.morphTargetInfluences ? Array.from(o.morphTargetInfluences) : null,
        morphPositions: (o.geometry.morphAttributes.position || []).length,
        morphNormals: (o.geometry.morphAttributes.normal || []).length,
        material: { name: mat.name, type: mat.type, vertexColors: mat.vertexColors, color: mat.color.toArray() },
        map: map ? { width: map.image.width, height: map.image.height, colorSpace: map.colorSpace } : null,
      });
    });
    // render: the face from the front, at the file's weights and with jawOpen at 1
    const canvas = document.getElementById("c");
    let render = null;
    try {
      const renderer = new THREE.WebGLRenderer({ canvas, preserveDrawingBuffer: true });
      renderer.setSize(256, 256, false);
      const scene = new THREE.Scene();
      scene.background = new THREE.Color(0, 0, 0);
      scene.add(new THREE.AmbientLight(0xffffff, 1.0));
      const light = new THREE.DirectionalLight(0xffffff, 2.0);
      light.position.set(0, 0, 1);
      scene.add(light);
      scene.add(gltf.scene);
      const box = new THREE.Box3().setFromObject(gltf.scene);
      const c = box.getCenter(new THREE.Vector3());
      const camera = new THREE.OrthographicCamera(-0.13, 0.13, 0.13, -0.13, 0.01, 10);
      camera.position.set(c.x, c.y + 0.02, c.z + 1.0);
      camera.lookAt(c.x, c.y + 0.02, c.z);
      const grab = () => {
        renderer.render(scene, camera);
        const gl = renderer.getContext();
        const px = new Uint8Array(256 * 256 * 4);
        gl.readPixels(0, 0, 256, 256, gl.RGBA, gl.UNSIGNED_BYTE, px);
        return Array.from(px);
      };
      const before = grab();
      const skin = [];
      gltf.scene.traverse((o) => { if (o.isMesh && o.morphTargetDictionary) skin.push(o); });
      for (const o of skin) o.morphTargetInfluences.fill(0);
      const neutral = grab();
      for (const o of skin) o.morphTargetInfluences[o.morphTargetDictionary["jawOpen"]] = 1.0;
      const open = grab();
      render = { size: 256, before, neutral, open };
    } catch (e) {
      render = { error: String(e) };
    }
    return { meshes, extras: gltf.parser.json.meshes.map((m) => m.extras || null), render };
  });
  result.errors = errors;
  process.stdout.write(JSON.stringify(result));
} finally {
  await browser.close();
}
