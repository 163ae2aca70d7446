/** The participant protocol (shared/guide/architecture.md), typed. */

import { getJson, postJson, request } from "./http";

export interface SessionState {
  token: string;
  study: { slug: string; title: string; question: string; status: string };
  trial_count: number;
  answered: number;
  next_trial_index: number | null;
  done: boolean;
  completed: boolean;
  completion_code: string | null;
  redirect_url: string | null;
  resumed?: boolean;
}

export interface StimulusRef {
  stimulus_id: number;
  fap_url: string;
  csv_url: string;
  json_url?: string;
  frozen: boolean;
}

export interface Trial {
  trial_index: number;
  trial_count: number;
  practice: boolean;
  block: number;
  question: string;
  left: StimulusRef;
  right: StimulusRef;
  audio_url: string;
  playback: { min_plays: number; max_replays: number; one_clock?: boolean };
  answered_choice: "left" | "right" | null;
}

const enc = encodeURIComponent;

export const startSession = (slug: string, externalId?: string) =>
  postJson<SessionState>(`/api/studies/${enc(slug)}/sessions`, externalId ? { external_id: externalId } : {});
export const getSession = (token: string) => getJson<SessionState>(`/api/sessions/${enc(token)}`);
export const getTrial = (token: string, index: number) => getJson<Trial>(`/api/sessions/${enc(token)}/trials/${index}`);
export const completeSession = (token: string) =>
  postJson<{ completion_code: string; redirect_url: string | null }>(`/api/sessions/${enc(token)}/complete`, {});
export const fetchMedia = (url: string) => request(url, { timeoutMs: 20000 });
