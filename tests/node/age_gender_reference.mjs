// Reference outputs of @vladmandic/face-api's AgeGenderNet (tfjs wasm backend) for rubi's
// agreement test (tests/unit/faceapi_age_agreement_test.cc).
// Usage: node age_gender_reference.mjs <job.json> <out.json>
//
// job.json: {"model_dir": ".../face-api", "cases": [{"id": "...", "raw": "case.f32"}]}; each raw
// file holds 112*112*3 little-endian float32, the preprocessed square RGB face in [0, 255], HWC
// (what the package's toBatchTensor(112) yields, so it neither pads nor resizes).
// out.json: {"backend": "...", "results": [{"id", "age", "male_probability", "gender",
// "gender_probability"}]}: the net's forward outputs and predictAgeAndGender's summary.
import fs from 'node:fs';
import { createRequire } from 'node:module';

const require = createRequire(import.meta.url);
const faceapi = require('@vladmandic/face-api/dist/face-api.node-wasm.js');

const tf = faceapi.tf;
const SIZE = 112;

async function main() {
  const [jobPath, outPath] = process.argv.slice(2);
  if (!jobPath || !outPath) throw new Error('usage: node age_gender_reference.mjs <job.json> <out.json>');
  const job = JSON.parse(fs.readFileSync(jobPath, 'utf8'));
  await tf.setBackend(process.env.RUBI_TFJS_BACKEND || 'wasm');
  await tf.ready();
  const net = faceapi.nets.ageGenderNet;
  await net.loadFromDisk(job.model_dir);
  const results = [];
  for (const c of job.cases) {
    const buf = fs.readFileSync(c.raw);
    if (buf.length !== SIZE * SIZE * 3 * 4) {
      throw new Error(`case ${c.id}: ${c.raw} has ${buf.length} bytes, expected ${SIZE * SIZE * 12}`);
    }
    const data = new Float32Array(buf.buffer, buf.byteOffset, SIZE * SIZE * 3);
    const input = tf.tensor4d(data, [1, SIZE, SIZE, 3], 'float32');
    const netInput = await faceapi.toNetInput(input);
    const out = net.forwardInput(netInput);
    const age = (await out.age.data())[0];
    const gender = Array.from(await out.gender.data());
    out.age.dispose();
    out.gender.dispose();
    const pred = await net.predictAgeAndGender(input);
    results.push({
      id: c.id,
      age,
      male_probability: gender[0],
      gender: pred.gender,
      gender_probability: pred.genderProbability,
    });
    input.dispose();
  }
  fs.writeFileSync(outPath, JSON.stringify({ backend: tf.getBackend(), results }));
}

main().catch((e) => {
  console.error(`age_gender_reference.mjs: ${e.stack || e}`);
  process.exit(1);
});
