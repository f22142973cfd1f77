"""The paper's tables and figures as the stages of one run; `reproduce` runs them in order."""
