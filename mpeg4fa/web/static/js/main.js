// Player page wiring: the talk list (/api/talks), play button, pause/resume button and time
// slider, the paper's emotion slider (Fig. 6: an expression and its intensity over the talk)
// and the background picker.
// `window.mpeg4fa` exposes the player to scripts (the browser tests use it).

import { Player } from "./player.js";

const $ = (id) => document.getElementById(id);

function hexColour(hex) {
  return [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16));
}

async function main() {
  const tables = await (await fetch("/api/fap-tables")).json();
  const player = new Player($("view"), tables);
  window.mpeg4fa = { player };
  const index = await (await fetch("/api/talks")).json();
  for (const t of index.talks) {
    const opt = document.createElement("option");
    opt.value = t.url;
    opt.textContent = t.duration ? `${t.name} (${Number(t.duration).toFixed(1)} s)` : t.name;
    $("talk").append(opt);
  }
  tables.expressions.forEach((name, i) => {
    const opt = document.createElement("option");
    opt.value = String(i);
    opt.textContent = name;
    $("expression").append(opt);
  });
  const emotion = () => {
    const v = $("expression").value;
    player.setExpression(v === "" ? null : Number(v), Number($("intensity").value));
  };
  $("expression").addEventListener("change", emotion);
  $("intensity").addEventListener("input", emotion);
  $("background").addEventListener("change", () => {
    const v = $("background").value;
    if (v === "file") $("background-file").click();
    else player.setBackground(v.startsWith("#") ? hexColour(v) : v);
  });
  $("background-file").addEventListener("change", async () => {
    const file = $("background-file").files[0];
    if (file) player.setBackground(await createImageBitmap(file));
  });
  const status = (text) => { $("status").textContent = text; };
  const play = async () => {
    const url = $("talk").value;
    if (!url) { status("no talks"); return; }
    status(`loading ${url}`);
    try {
      const stats = await player.load(url);
      status(stats.errors.length ? `errors: ${stats.errors.join("; ")}` : "playing");
    } catch (e) {
      status(`error: ${e.message}`);
      player.stats.errors.push(String(e));
    }
  };
  $("play").addEventListener("click", play);
  $("pause").addEventListener("click", () => {
    if (player.playing) player.pause();
    else player.resume();
  });
  // the slider spans what has been received: a talk still loading cannot be sought past it
  $("seek").addEventListener("input", () => player.seek(Number($("seek").value)));
  const position = () => {
    const received = player.receivedS;
    const t = player.currentTime;
    $("seek").max = received.toFixed(2);
    $("seek").value = t.toFixed(2);
    $("time").textContent = `${t.toFixed(2)} s of ${received.toFixed(2)} s` +
      (player.ended ? "" : " received");
    $("pause").disabled = !player.info;
    $("pause").textContent = player.playing ? "Pause" : "Resume";
    requestAnimationFrame(position);
  };
  requestAnimationFrame(position);
  setInterval(() => {
    const s = player.stats;
    $("stats").textContent = `bytes ${s.bytes}\nheader ${s.headerBytes}\nframes drawn ${s.framesDrawn}` +
      `\nFAP frames ${player.frames.length}\ndrops ${s.drops.length}`;
  }, 500);
  const params = new URLSearchParams(location.search);
  if (params.has("talk")) {
    $("talk").value = params.get("talk");
    play();
  } else {
    status(`${index.talks.length} talk(s)`);
  }
}

main().catch((e) => {
  $("status").textContent = `error: ${e.message}`;
  window.mpeg4faError = String(e);
});
