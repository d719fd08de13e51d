#!/usr/bin/env python3
"""A loopback stand-in for an OpenAI-compatible VLM (chat completions), for making the VLM
sample recording without a model or a key. It reads the offered frontier ids from the prompt
("with ids: 1, 2, 5"), scores them by a fixed rule on the prompt (the highest id scores best, so
the answers differ from the offline planners'; a prompt saying "prefer the lowest id" makes the
lowest best, so a prompt edit changes the answer), and answers in the planner's JSON with per-frontier
descriptions, reasoning and a confidence, reporting token usage as real endpoints do. A
re-verification prompt (the verifier's action list) is answered "confirm".

Usage: mock_vlm.py PORT   (serves until killed; prints "ready on <port>" when listening; port 0
picks a free one)
"""
import json
import re
import sys
from http.server import BaseHTTPRequestHandler, HTTPServer


def prompt_text(body):
    parts = []
    for m in body.get("messages", []):
        c = m.get("content")
        if isinstance(c, str):
            parts.append(c)
        elif isinstance(c, list):
            parts.extend(p.get("text", "") for p in c if p.get("type") == "text")
    return "\n".join(parts)


def answer(text):
    if "one of: forward, backward, turn_left, turn_right, confirm, leave" in text:
        # The re-verification's action decision: confirm what the view shows.
        return json.dumps({"observation": "the candidate is in the middle of the view", "reasoning": "it looks like the target", "action": "confirm", "confidence": 0.8})
    m = re.search(r"with ids: ([0-9, ]+)", text)
    if not m:
        return "OK"
    ids = [int(i) for i in m.group(1).replace(" ", "").split(",") if i]
    best = min(ids) if "prefer the lowest id" in text.lower() else max(ids)
    frontiers = [
        {"frontier_id": i, "description": f"frontier {i}: {'a doorway into unexplored space' if i == best else 'an area mostly explored'}", "score": 8 if i == best else 3}
        for i in ids
    ]
    reasoning = f"Frontier {best} opens into the largest unexplored region; the others lead to space already seen."
    return json.dumps({"frontiers": frontiers, "reasoning": reasoning, "chosen_frontier": best, "confidence": 0.6})


class Handler(BaseHTTPRequestHandler):
    def do_POST(self):
        body = json.loads(self.rfile.read(int(self.headers.get("Content-Length", 0))) or b"{}")
        text = prompt_text(body)
        reply = {
            "id": "chatcmpl-mock",
            "object": "chat.completion",
            "model": body.get("model", "mock"),
            "choices": [{"index": 0, "message": {"role": "assistant", "content": answer(text)}, "finish_reason": "stop"}],
            "usage": {"prompt_tokens": len(text.split()), "completion_tokens": 60, "total_tokens": len(text.split()) + 60},
        }
        data = json.dumps(reply).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *args):
        pass


def main():
    server = HTTPServer(("127.0.0.1", int(sys.argv[1])), Handler)
    print(f"ready on {server.server_address[1]}", flush=True)
    server.serve_forever()


if __name__ == "__main__":
    main()
