// Runs the Khronos glTF-Validator on one file with external resources resolved beside it and prints
// the JSON report on stdout. Exit 0 when the validator ran (whatever it found), 2 when it could not.
import { createRequire } from 'node:module';
import { readFile } from 'node:fs/promises';
import path from 'node:path';

const require = createRequire(path.join(process.env.PINNBAKE_JS_DIR, 'node_modules', '/'));
const validator = require('gltf-validator');

const file = process.argv[2];
try {
  const data = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(data, {
    uri: path.basename(file),
    maxIssues: 1000,
    externalResourceFunction: async (uri) =>
      new Uint8Array(await readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)))),
  });
  process.stdout.write(JSON.stringify(report));
} catch (e) {
  process.stderr.write(String(e) + '\n');
  process.exit(2);
}
