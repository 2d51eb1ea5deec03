// node validate.mjs FILE.glb -> prints the Khronos glTF validator's report (JSON) on stdout
import { readFile } from "node:fs/promises";
import validator from "gltf-validator";

const path = process.argv[2];
const data = new Uint8Array(await readFile(path));
const report = await validator.validateBytes(data, { maxIssues: 1000, format: "glb" });
process.stdout.write(JSON.stringify(report, null, 1));
