//! gsnav-sim: environments for the navigator (work in progress, see issue "Simulator").
