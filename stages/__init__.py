"""One thin module per DVC stage (dvc.yaml); stage.py holds their shared start-up and wrap-up."""
