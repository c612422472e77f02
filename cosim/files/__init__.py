"""Files: tables on disk (CSV and Parquet), figures, atomic writes, output-path checks and the text of
option values; nothing of the project is imported here."""
