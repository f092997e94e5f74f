"""Scoring: the agent protocol, the per-task evaluation protocol, normalized scores, the leaderboard."""
