//! Disturbance profiles and where they enter the loop (placeholder, filled in by the profiles work).
