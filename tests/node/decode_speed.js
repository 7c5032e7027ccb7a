// Times the decoding of a trace's per-sample messages the way Foxglove's app decodes them:
// JSON.parse of the UTF-8 text for a JSON trace, protobufjs toObject(decode(), {defaults: true})
// from the channel's own FileDescriptorSet for a protobuf trace.  Prints JSON: per topic the
// messages, bytes and nanoseconds per message (best of 5 passes over the topic's messages).
// Usage: node decode_speed.js FILE.mcap   (a measurement for docs/trace.md, not a test)
"use strict";
const fs = require("node:fs/promises");
const { McapIndexedReader } = require("@mcap/core");
const { FileHandleReadable } = require("@mcap/nodejs");
const { loadDecompressHandlers } = require("@mcap/support");
const protobufjs = require("protobufjs");
const { FileDescriptorSet } = require("protobufjs/ext/descriptor");

async function main(path) {
  const handle = await fs.open(path, "r");
  const reader = await McapIndexedReader.Initialize({
    readable: new FileHandleReadable(handle), decompressHandlers: await loadDecompressHandlers() });
  const byTopic = {};
  for await (const msg of reader.readMessages()) {
    const ch = reader.channelsById.get(msg.channelId);
    if (!["/path", "/joints", "/conditioning", "/bars", "/tf"].includes(ch.topic)) continue;
    (byTopic[ch.topic] ??= { ch, data: [] }).data.push(msg.data);
  }
  const out = {};
  const text = new TextDecoder();
  for (const [topic, { ch, data }] of Object.entries(byTopic)) {
    const sch = reader.schemasById.get(ch.schemaId);
    let decode;
    if (ch.messageEncoding === "json") {
      decode = (d) => JSON.parse(text.decode(d));
    } else {
      const root = protobufjs.Root.fromDescriptor(FileDescriptorSet.decode(sch.data));
      root.resolveAll();
      const type = root.lookupType(sch.name);
      decode = (d) => type.toObject(type.decode(d), { defaults: true });
    }
    let best = Infinity, sink = 0;
    for (let pass = 0; pass < 5; pass++) {
      const t0 = process.hrtime.bigint();
      for (const d of data) sink += Object.keys(decode(d)).length;
      best = Math.min(best, Number(process.hrtime.bigint() - t0));
    }
    out[topic] = { messages: data.length, bytes: data.reduce((a, d) => a + d.byteLength, 0) / data.length,
                   ns_per_message: best / data.length, fields: sink / 5 / data.length };
  }
  await handle.close();
  process.stdout.write(JSON.stringify(out) + "\n");
}
main(process.argv[2]).catch((e) => { process.stderr.write(String(e && e.stack || e) + "\n"); process.exit(1); });
