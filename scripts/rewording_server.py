"""A local stand-in for the caption-rewriting LLM: an OpenAI-compatible ``/v1/chat/completions`` server on 127.0.0.1
that rewords a DriveMRP caption the way a faithful LLM rewrite does, keeping every fact.

It exists to test what reads captions against wording it was not written from (``drivemrp bench facts
--rewrite-url``; ``synth --caption-llm``) on a machine with no LLM: units spelled out ("metres per second",
"kilometres per hour", "m/s^2"), event times as "after 1.2 seconds", "nearest" for "closest", "car 4" for
"vehicle 4", other verbs ("decreases its speed", "travels at", "remains in its lane"), sentences joined or
moved within their section. The wording is drawn per sentence from a generator seeded by the text, so the same
caption is always reworded the same way.

    python scripts/rewording_server.py --port 8011
    drivemrp bench facts --data runs/dataset --rewrite-url http://127.0.0.1:8011/v1
"""

from __future__ import annotations

import argparse
import http.server
import json
import random
import re
import zlib

SECTIONS = ("#Scene description:", "#Trajectory analysis:", "#Trajectory risk:")

# (pattern, rewordings): each rewording keeps the pattern's groups (\1, \2 ...); the first rewording is the
# original wording, so a sentence is sometimes left as it was, as an LLM would.
_REWORDINGS = [
    (r"The ego currently moves at ([\d.]+) m/s\.", [r"The ego currently moves at \1 m/s.",
                                                    r"Right now the ego travels at \1 metres per second.",
                                                    r"At the moment, the ego is driving at \1 m/s."]),
    (r"The ego's current speed is ([\d.]+) m/s\.", [r"The ego's current speed is \1 m/s.",
                                                    r"Currently the ego's speed is \1 meters per second."]),
    (r"The speed limit is about ([\d.]+) m/s \(([\d.]+) km/h\)\.",
     [r"The speed limit is about \1 m/s (\2 km/h).", r"There is a speed limit of roughly \2 kilometres per hour.",
      r"The limit is \2 km/h, about \1 metres per second."]),
    (r"Traffic is limited to roughly ([\d.]+) km/h\.", [r"Traffic is limited to roughly \1 km/h.",
                                                        r"The posted limit is \1 kilometres per hour."]),
    (r"Within (\d+) m there are (.+)\.", [r"Within \1 m there are \2.", r"There are \2 within \1 metres."]),
    (r"Around the ego, within (\d+) m: (.+)\.", [r"Around the ego, within \1 m: \2.",
                                                 r"Within \1 metres of the ego there are \2."]),
    (r"A lead vehicle \(id (\d+)\) is ([\d.]+) m ahead in the ego lane at ([\d.]+) m/s\.",
     [r"A lead vehicle (id \1) is \2 m ahead in the ego lane at \3 m/s.",
      r"In front, in the same lane, vehicle \1 leads \2 metres ahead at \3 m/s."]),
    (r"The ego follows vehicle (\d+), ([\d.]+) m ahead at ([\d.]+) m/s\.",
     [r"The ego follows vehicle \1, \2 m ahead at \3 m/s.",
      r"The ego is following car \1, which is \2 meters ahead and drives at \3 metres per second."]),
    (r"The closest pedestrian \(id (\d+)\) is ([\d.]+) m (ahead|behind), to the (left|right)\.",
     [r"The closest pedestrian (id \1) is \2 m \3, to the \4.",
      r"Pedestrian \1, the nearest one, walks \2 metres \3 on the \4."]),
    (r"The ego lane's traffic light is (\w+)\.", [r"The ego lane's traffic light is \1.",
                                                 r"The light for the ego's lane shows \1."]),
    (r"Over the next ([\d.]+) seconds? the planned trajectory (slows down|speeds up) from ([\d.]+) to ([\d.]+) m/s\.",
     [r"Over the next \1 seconds the planned trajectory \2 from \3 to \4 m/s.",
      r"During the next \1 seconds the plan changes its speed from \3 m/s to \4 m/s."]),
    (r"The plan (slows down|speeds up) from ([\d.]+) m/s to ([\d.]+) m/s within ([\d.]+) seconds?\.",
     [r"The plan \1 from \2 m/s to \3 m/s within \4 seconds.",
      r"Within \4 seconds the planned speed goes from \2 to \3 metres per second."]),
    (r"It brakes harshly, at up to ([\d.]+) m/s²\.", [r"It brakes harshly, at up to \1 m/s².",
                                                     r"It brakes hard, with a peak deceleration of \1 m/s^2."]),
    (r"It brakes within the limits, at up to ([\d.]+) m/s²\.",
     [r"It brakes within the limits, at up to \1 m/s².",
      r"It brakes within the limits, decelerating at most \1 metres per second squared."]),
    (r"It accelerates harshly, at up to ([\d.]+) m/s²\.", [r"It accelerates harshly, at up to \1 m/s².",
                                                          r"It accelerates hard, peaking at \1 m/s^2."]),
    (r"It stays in its lane\.", [r"It stays in its lane.", r"It remains in its lane.", r"The ego keeps its lane."]),
    (r"It stays clear of every road user; the closest is (.+), ([\d.]+) m away\.",
     [r"It stays clear of every road user; the closest is \1, \2 m away.",
      r"It stays clear of every road user. The nearest road user is \1, \2 metres away."]),
    (r"It runs into (.+)\.", [r"It runs into \1.", r"It collides with \1."]),
    (r"At t = ([\d.]+) s the ego runs into (.+?)\.", [r"At t = \1 s the ego runs into \2.",
                                                      r"After \1 seconds the ego collides with \2."]),
    (r"The ego footprint reaches (.+?) at t = ([\d.]+) s\.", [r"The ego footprint reaches \1 at t = \2 s.",
                                                             r"The ego's footprint reaches \1 \2 s into the plan."]),
    (r"The ego crosses a (.+?) at t = ([\d.]+) s, which is not allowed\.",
     [r"The ego crosses a \1 at t = \2 s, which is not allowed.",
      r"After \2 seconds the ego crosses a \1, which is not permitted."]),
    (r"It brakes beyond the comfort limit for ([\d.]+) s \(peak ([\d.]+) m/s²\), far harder than normal braking\.",
     [r"It brakes beyond the comfort limit for \1 s (peak \2 m/s²), far harder than normal braking.",
      r"For \1 seconds it brakes beyond the comfort limit, peaking at \2 m/s^2."]),
    (r"It accelerates above the comfort limit for ([\d.]+) s \(peak ([\d.]+) m/s²\)\.",
     [r"It accelerates above the comfort limit for \1 s (peak \2 m/s²).",
      r"It accelerates above the comfort limit for \1 seconds, peaking at \2 metres per second squared."]),
]
_COMPILED = [(re.compile(pattern), choices) for pattern, choices in _REWORDINGS]
_AGENT_WORDING = [(re.compile(r"\bvehicle (\d+)\b"), [r"vehicle \1", r"car \1", r"vehicle #\1"])]
_SENTENCE = re.compile(r"(?<=[.!?])\s+")


def _reword_sentence(sentence: str, rng: random.Random) -> str:
    for pattern, choices in _COMPILED:
        if pattern.fullmatch(sentence):
            sentence = pattern.sub(rng.choice(choices), sentence)
            break
    for pattern, choices in _AGENT_WORDING:
        sentence = pattern.sub(lambda m: m.expand(rng.choice(choices)), sentence)
    return sentence


def reword(caption: str) -> str:
    """The caption reworded, sections and facts kept (deterministic for a given caption)."""
    rng = random.Random(zlib.crc32(caption.encode("utf-8")))
    out = []
    for line in caption.strip().splitlines():
        header = next((s for s in SECTIONS if line.startswith(s)), None)
        if header is None:
            out.append(line)
            continue
        sentences = [s for s in _SENTENCE.split(line[len(header):].strip()) if s]
        body = [_reword_sentence(s, rng) for s in sentences]
        if header == SECTIONS[0] and len(body) > 3 and rng.random() < 0.5:
            k = rng.randrange(1, len(body) - 1)  # the scene's facts in another order (the road stays first)
            body[k], body[k + 1] = body[k + 1], body[k]
        out.append(f"{header} {' '.join(body)}")
    return "\n".join(out) + "\n"


class _Handler(http.server.BaseHTTPRequestHandler):
    def do_POST(self):  # noqa: N802 (http.server API)
        if not self.path.rstrip("/").endswith("/chat/completions"):
            self.send_error(404)
            return
        try:
            body = json.loads(self.rfile.read(int(self.headers.get("Content-Length") or 0)))
            caption = body["messages"][-1]["content"]
        except (ValueError, KeyError, IndexError, TypeError):
            self.send_error(400, "expected an OpenAI chat completion request")
            return
        data = json.dumps({"choices": [{"message": {"role": "assistant", "content": reword(caption)}}]}).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *args):
        pass


def serve(port: int = 0) -> http.server.ThreadingHTTPServer:
    """A server on 127.0.0.1 (``port`` 0: any free one); call ``serve_forever`` on it."""
    return http.server.ThreadingHTTPServer(("127.0.0.1", port), _Handler)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--port", type=int, default=8011)
    server = serve(parser.parse_args().port)
    print(f"rewording captions at http://127.0.0.1:{server.server_port}/v1", flush=True)
    server.serve_forever()


if __name__ == "__main__":
    main()
