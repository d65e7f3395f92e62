"""What results say: metrics, tables, plots, reports, pictures, videos, published figures, offline evaluation."""
