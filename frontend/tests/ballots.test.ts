import { afterEach, describe, expect, it } from "vitest";

import { BallotQueue, type Ballot, type BallotEvent, type StorageLike } from "../src/api/ballots";
import { ApiError, NetworkError } from "../src/api/http";

class MemoryStorage implements StorageLike {
  data = new Map<string, string>();
  getItem(k: string) {
    return this.data.get(k) ?? null;
  }
  setItem(k: string, v: string) {
    this.data.set(k, v);
  }
  removeItem(k: string) {
    this.data.delete(k);
  }
}

/** A fake server following the protocol: 201 new, 200 same again, 409 different choice. */
class FakeServer {
  stored = new Map<number, string>();
  online = true;
  /** Store the ballot but lose the response (the network drops after the server wrote it). */
  dropNextResponse = false;
  closed = false;
  calls: Ballot[] = [];
  inFlight = 0;
  maxInFlight = 0;
  send = async (b: Ballot): Promise<{ status: number }> => {
    this.calls.push(b);
    this.inFlight++;
    this.maxInFlight = Math.max(this.maxInFlight, this.inFlight);
    await Promise.resolve();
    this.inFlight--;
    if (!this.online) throw new NetworkError("cannot reach the server (are you offline?)");
    if (this.closed) throw new ApiError(409, "study_not_open", "study 'demo' is closed; ballots are no longer accepted");
    const prev = this.stored.get(b.trial_index);
    if (prev !== undefined && prev !== b.choice) throw new ApiError(409, "ballot_conflict", `trial ${b.trial_index} already has ${prev}`);
    const status = prev === undefined ? 201 : 200;
    this.stored.set(b.trial_index, b.choice);
    if (this.dropNextResponse) {
      this.dropNextResponse = false;
      throw new NetworkError("connection reset");
    }
    return { status };
  };
}

const ballot = (i: number, choice: "left" | "right" = "left"): Ballot => ({ trial_index: i, choice, response_ms: 800 + i, plays: 1 });

function setup(server = new FakeServer(), storage = new MemoryStorage()) {
  const timers: (() => void)[] = [];
  const queue = new BallotQueue({
    token: "tok-abcdefghijklmnop",
    storage,
    send: server.send,
    retryDelaysMs: [1000],
    setTimer: (fn) => timers.push(fn),
    clearTimer: () => undefined,
  });
  const events: BallotEvent[] = [];
  queue.on((e) => events.push(e));
  return { queue, server, storage, timers, events };
}

let open: BallotQueue[] = [];
afterEach(() => {
  open.forEach((q) => q.dispose());
  open = [];
});

describe("BallotQueue", () => {
  it("delivers a ballot and empties the queue", async () => {
    const { queue, server, events } = setup();
    open.push(queue);
    await queue.enqueue(ballot(0));
    expect(server.stored.get(0)).toBe("left");
    expect(queue.pending()).toEqual([]);
    expect(events.find((e) => e.kind === "delivered")).toMatchObject({ stored: true });
  });

  it("offline: queues, persists, and retries once online", async () => {
    const { queue, server, storage, timers, events } = setup();
    open.push(queue);
    server.online = false;
    await queue.enqueue(ballot(0));
    await queue.enqueue(ballot(1, "right"));
    expect(queue.pending().map((b) => b.trial_index)).toEqual([0, 1]);
    expect(events.some((e) => e.kind === "offline")).toBe(true);
    expect(JSON.parse(storage.getItem(queue.key)!).queue).toHaveLength(2);
    expect(timers.length).toBeGreaterThan(0);
    server.online = true;
    window.dispatchEvent(new Event("online"));
    await queue.flush();
    expect([...server.stored.entries()]).toEqual([
      [0, "left"],
      [1, "right"],
    ]);
    expect(queue.pending()).toEqual([]);
  });

  it("survives a reload: a new queue on the same storage sends what was left", async () => {
    const storage = new MemoryStorage();
    const server = new FakeServer();
    server.online = false;
    const first = setup(server, storage);
    await first.queue.enqueue(ballot(3));
    first.queue.dispose();
    server.online = true;
    const second = setup(server, storage);
    open.push(second.queue);
    await second.queue.flush();
    expect(server.stored.get(3)).toBe("left");
    expect(second.queue.deliveredIndices()).toEqual([3]);
  });

  it("a 200 on a retry counts as delivered (the first response was lost)", async () => {
    const { queue, server, events } = setup();
    open.push(queue);
    server.dropNextResponse = true;
    await queue.enqueue(ballot(5));
    expect(queue.pending()).toHaveLength(1); // the client does not know it was stored
    await queue.flush();
    expect(queue.pending()).toEqual([]);
    expect(events.filter((e) => e.kind === "delivered")).toEqual([{ kind: "delivered", ballot: ballot(5), stored: false }]);
    expect(server.stored.size).toBe(1);
  });

  it("surfaces a 409 conflict and drops that ballot without retrying it", async () => {
    const { queue, server, events } = setup();
    open.push(queue);
    server.stored.set(2, "right");
    await queue.enqueue(ballot(2, "left"));
    expect(events.find((e) => e.kind === "conflict")).toMatchObject({ kind: "conflict", ballot: { trial_index: 2 } });
    expect(queue.pending()).toEqual([]);
    expect(server.stored.get(2)).toBe("right");
    await queue.flush();
    expect(server.calls).toHaveLength(1);
  });

  it("never queues a trial twice and never sends concurrently", async () => {
    const { queue, server } = setup();
    open.push(queue);
    server.online = false;
    await Promise.all([queue.enqueue(ballot(0)), queue.enqueue(ballot(0)), queue.enqueue(ballot(1))]);
    expect(queue.pending().map((b) => b.trial_index)).toEqual([0, 1]);
    server.online = true;
    await Promise.all([queue.flush(), queue.flush(), queue.flush()]);
    expect(server.maxInFlight).toBe(1);
    const sentOk = server.calls.filter((b, i, all) => all.findIndex((c) => c.trial_index === b.trial_index) === i);
    expect(sentOk.map((b) => b.trial_index)).toEqual([0, 1]);
    // once delivered, enqueueing the same trial again sends nothing
    const before = server.calls.length;
    await queue.enqueue(ballot(0));
    expect(server.calls.length).toBe(before);
  });

  it("a closed study: the ballot is kept aside with the server's message, not lost", async () => {
    const { queue, server, events } = setup();
    open.push(queue);
    server.closed = true;
    await queue.enqueue(ballot(7));
    const rejected = events.find((e) => e.kind === "rejected");
    expect(rejected).toMatchObject({ code: "study_not_open", status: 409 });
    expect(queue.rejected()).toEqual([{ ballot: ballot(7), code: "study_not_open", message: "study 'demo' is closed; ballots are no longer accepted" }]);
  });
});
