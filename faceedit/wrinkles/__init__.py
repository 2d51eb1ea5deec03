"""Expression wrinkles (Hong et al. 2020, Sec. 2.2.1-2.2.2): regions in the model's UV space,
patch features, the wrinkle table, matching (Eq. 5-6), building the table, neutralization and
synthesis as texture hooks.  No Qt."""
