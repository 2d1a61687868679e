"""The compiled step (docs/model.md §6, §11): the loop, its algebra by topic, the contact channels, the
contact law and the moving hat."""
