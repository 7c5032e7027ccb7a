// Reads an MCAP file with @mcap/core's McapIndexedReader (the reader Foxglove's app is built on)
// and prints what it found as JSON on stdout: counts per topic, statistics, attachments, metadata.
// Usage: node read_trace.js FILE.mcap    (exit 1 with a message on stderr if the file is rejected)
"use strict";
const fs = require("node:fs/promises");
const { McapIndexedReader } = require("@mcap/core");
const { FileHandleReadable } = require("@mcap/nodejs");
const { loadDecompressHandlers } = require("@mcap/support");

async function main(path) {
  const handle = await fs.open(path, "r");
  try {
    const reader = await McapIndexedReader.Initialize({
      readable: new FileHandleReadable(handle),
      decompressHandlers: await loadDecompressHandlers(),
    });
    const decoder = new TextDecoder();
    const topics = {};
    for (const ch of reader.channelsById.values()) topics[ch.topic] = 0;
    let count = 0, badJson = 0, decreasing = 0, last = -1n;
    for await (const msg of reader.readMessages({ validateCrcs: true })) {
      const ch = reader.channelsById.get(msg.channelId);
      topics[ch.topic] += 1;
      count += 1;
      if (msg.logTime < last) decreasing += 1;
      last = msg.logTime;
      try { JSON.parse(decoder.decode(msg.data)); } catch { badJson += 1; }
    }
    const attachments = [];
    for await (const a of reader.readAttachments({ validateCrcs: true })) {
      attachments.push({ name: a.name, mediaType: a.mediaType, size: a.data.byteLength });
    }
    const metadata = {};
    for await (const m of reader.readMetadata()) metadata[m.name] = Object.fromEntries(m.metadata);
    const st = reader.statistics;
    const out = {
      message_count: count,
      topics,
      bad_json: badJson,
      decreasing_times: decreasing,
      chunk_count: reader.chunkIndexes.length,
      schemas: [...reader.schemasById.values()].map((s) => ({ name: s.name, encoding: s.encoding })),
      statistics: st && {
        message_count: Number(st.messageCount),
        chunk_count: st.chunkCount,
        attachment_count: st.attachmentCount,
        metadata_count: st.metadataCount,
        message_start_time: st.messageStartTime.toString(),
        message_end_time: st.messageEndTime.toString(),
      },
      attachments,
      metadata,
    };
    process.stdout.write(JSON.stringify(out) + "\n");
  } finally {
    await handle.close();
  }
}

main(process.argv[2]).catch((err) => {
  process.stderr.write(`read_trace: ${err && err.message ? err.message : err}\n`);
  process.exit(1);
});
