"""The page of the HTML export: one self-contained document with meshcat's viewer inlined, the
recorded packets embedded and replayed in order, an overlay with the title, clock and legend.

The viewer's script and the packets (meshes, keyframes) are embedded gzip-compressed (and in
base64), and the page unpacks them with the browser's own ``DecompressionStream`` (Chromium 80,
Firefox 113, Safari 16.4 and later): the paper robot's 20 s page is about a third of its size
inlined as it is, and a browser without it says so in the overlay."""

from __future__ import annotations

import base64
import gzip
import html
import json
import re
from collections.abc import Iterable
from importlib import resources
from typing import Any

from ..errors import MobmanError

__all__ = ["html_page", "packed"]


def _viewer_js() -> str:
    try:
        src = (resources.files("meshcat") / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
    except (FileNotFoundError, ModuleNotFoundError, OSError) as exc:  # pragma: no cover - broken install
        raise MobmanError(
            f"meshcat's viewer JavaScript (meshcat/viewer/dist/main.min.js) is missing: {exc}"
        ) from exc
    # Packed, then evaluated by the page: a source map comment would make developer tools
    # fetch a file that is not there.
    src = re.sub(r"//[#@] sourceMappingURL=\S*", "", src)
    return src


_PAGE_JS = r"""
(async function () {
  "use strict";
  var overlay = document.getElementById("mobman-clock");
  function bytesOf(id) {
    var bin = atob(document.getElementById(id).textContent.trim()), n = bin.length;
    var out = new Uint8Array(n);
    for (var i = 0; i < n; i++) out[i] = bin.charCodeAt(i);
    return out;
  }
  async function inflate(id) {  // gzip, decompressed by the browser itself
    var stream = new Blob([bytesOf(id)]).stream().pipeThrough(new DecompressionStream("gzip"));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  }
  try {
    (0, eval)(new TextDecoder().decode(await inflate("mobman-viewer")));  // defines MeshCat
    var blob = await inflate("mobman-packets");
  } catch (err) {
    if (overlay) overlay.textContent = "this browser cannot unpack the page (DecompressionStream): " + err;
    throw err;
  }
  var scene = JSON.parse(document.getElementById("mobman-scene").textContent), offset = 0;
  function take(lengths) {
    var out = [];
    for (var i = 0; i < lengths.length; i++) {
      out.push(blob.slice(offset, offset + lengths[i]));
      offset += lengths[i];
    }
    return out;
  }
  var packets = take(scene.packets), animation = take(scene.animation);
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  window.viewer = viewer;
  function replay(list) {
    for (var i = 0; i < list.length; i++) {
      try { viewer.handle_command_bytearray(list[i]); }
      catch (err) { console.error("mobman_pin: command " + i + " failed", err); }
    }
  }
  replay(packets);
  // Default view. meshcat rotates its scene by -90° about x (three.js is y-up) and puts the
  // camera under a node rotated back, so camera coordinates are (x, z, -y) of the world's.
  try {
    var c = scene.camera, cam = viewer.camera;
    var yup = function (p) { return [p[0], p[2], -p[1]]; };
    var p = yup(c.position), g = yup(c.target);
    cam.position.set(p[0], p[1], p[2]);
    cam.far = c.far;
    cam.updateProjectionMatrix();
    viewer.controls.target.set(g[0], g[1], g[2]);
    viewer.controls.update();
    viewer.set_dirty();
  } catch (err) { console.error("mobman_pin: camera setup failed", err); }
  replay(animation);
  var clock = overlay, info = scene.clock;
  if (clock && info) {
    var tick = function () {
      var a = viewer.animator, tc = (a && info.duration > 0) ? a.time : 0;
      clock.textContent = "t = " + (info.t0 + tc * info.speed).toFixed(2) + " s / " +
        (info.t0 + info.duration).toFixed(2) + " s" + (info.speed !== 1 ? "  (×" + info.speed + ")" : "");
      requestAnimationFrame(tick);
    };
    tick();
  }
})();
"""

_PAGE_CSS = """
body { margin: 0; overflow: hidden; font-family: sans-serif; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#mobman-overlay { position: absolute; left: 8px; top: 8px; padding: 6px 10px; font-size: 13px;
  background: rgba(255, 255, 255, 0.78); border-radius: 4px; color: #222; pointer-events: none; }
#mobman-overlay .title { font-weight: bold; margin-bottom: 2px; }
#mobman-overlay ul { list-style: none; margin: 4px 0 0 0; padding: 0; }
#mobman-overlay li { margin: 1px 0; white-space: nowrap; }
#mobman-overlay .swatch { display: inline-block; width: 22px; height: 0; margin-right: 6px;
  vertical-align: middle; border-top: 3px solid; }
"""


def html_page(
    title: str,
    packets: list[bytes],
    animation: list[bytes],
    camera: dict[str, Any],
    clock: dict[str, float] | None,
    legend: list[tuple[str, int, bool]],
) -> Iterable[bytes]:
    """The HTML document, as chunks of UTF-8 bytes."""
    scene = {
        "format": "mobman_pin meshcat packets v2: their lengths here; the packets themselves "
        "concatenated in #mobman-packets (gzip, base64), replayed with handle_command_bytearray",
        "packets": [len(p) for p in packets],
        "animation": [len(p) for p in animation],
        "camera": camera,
        "clock": clock,
    }
    items = "".join(
        f'<li><span class="swatch" style="border-top-color:#{color:06x};'
        f'border-top-style:{"dashed" if dashed else "solid"}"></span>{html.escape(label)}</li>'
        for label, color, dashed in legend
    )
    esc = html.escape(title)
    head = (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="generator" content="mobman_pin.viz.export_html">\n'
        f"<title>{esc}</title>\n<style>{_PAGE_CSS}</style>\n</head>\n<body>\n"
        '<div id="meshcat-pane"></div>\n'
        f'<div id="mobman-overlay"><div class="title">{esc}</div><div id="mobman-clock"></div>'
        f"{'<ul>' + items + '</ul>' if items else ''}</div>\n"
    )
    yield head.encode("utf-8")
    yield b'<script id="mobman-viewer" type="application/gzip;base64">'
    yield packed(_viewer_js().encode("utf-8"))
    yield b'</script>\n<script id="mobman-scene" type="application/json">'
    # JSON of ASCII strings and numbers: no '<', so it cannot close the script element.
    yield json.dumps(scene, separators=(",", ":"), allow_nan=False).encode("ascii")
    yield b'</script>\n<script id="mobman-packets" type="application/gzip;base64">'
    yield packed(b"".join([*packets, *animation]))
    yield b"</script>\n<script>"
    yield _PAGE_JS.encode("utf-8")
    yield b"</script>\n</body>\n</html>\n"


def packed(data: bytes) -> bytes:
    """``data`` gzip-compressed (no timestamp: the same page for the same motion) and in
    base64, as the page embeds it (the viewer's 0.85 MB script is 0.3 MB so)."""
    return base64.b64encode(gzip.compress(data, compresslevel=9, mtime=0))
