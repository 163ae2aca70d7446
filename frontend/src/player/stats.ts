/**
 * The player's own instrumentation, published as `window.__vispro_stats` for the e2e tests
 * and benchmarks/bench_player.py, and summarised into every ballot.
 */

export interface StatsSummary {
  fps: number;
  frames: number;
  drift_p50_ms: number;
  drift_p99_ms: number;
  drift_max_ms: number;
  lr_frame_diff_max: number;
  click_to_play_ms: number | null;
  playing_s: number;
  plays: number;
}

export function percentile(values: readonly number[], p: number): number {
  if (values.length === 0) return 0;
  const sorted = [...values].sort((a, b) => a - b);
  const rank = (p / 100) * (sorted.length - 1);
  const lo = Math.floor(rank);
  const hi = Math.ceil(rank);
  return sorted[lo] + (sorted[hi] - sorted[lo]) * (rank - lo);
}

export class PlayerStats {
  private drifts: number[] = [];
  private lrMax = 0;
  private frames = 0;
  private playingMs = 0;
  private lastFrameMs: number | null = null;
  clickToPlayMs: number | null = null;
  plays = 0;

  /** One rendered frame while the audio plays. */
  recordFrame(nowMs: number, driftMs: number, lrFrameDiff: number): void {
    this.frames += 1;
    this.drifts.push(Math.abs(driftMs));
    this.lrMax = Math.max(this.lrMax, lrFrameDiff);
    if (this.lastFrameMs !== null) this.playingMs += nowMs - this.lastFrameMs;
    this.lastFrameMs = nowMs;
  }

  /** The audio paused or ended: the next frame starts a new interval. */
  pause(): void {
    this.lastFrameMs = null;
  }

  summary(): StatsSummary {
    const intervals = Math.max(this.frames - 1, 0);
    return {
      fps: this.playingMs > 0 ? (intervals * 1000) / this.playingMs : 0,
      frames: this.frames,
      drift_p50_ms: percentile(this.drifts, 50),
      drift_p99_ms: percentile(this.drifts, 99),
      drift_max_ms: this.drifts.length ? Math.max(...this.drifts) : 0,
      lr_frame_diff_max: this.lrMax,
      click_to_play_ms: this.clickToPlayMs,
      playing_s: this.playingMs / 1000,
      plays: this.plays,
    };
  }

  publish(): void {
    (window as unknown as { __vispro_stats: StatsSummary }).__vispro_stats = this.summary();
  }
}
