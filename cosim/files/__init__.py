"""Result tables on disk (CSV and Parquet) and atomic writes; nothing of the project is imported here."""
