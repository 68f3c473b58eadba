"""The paper's experiments (letters, feeding, peg) as runners with figures and summaries, their datasets and the
shipped models."""
