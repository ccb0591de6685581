// Resident memory of this process, for training and benchmark reports.
#pragma once

namespace octb {

/// Resident set size now, in MiB (/proc/self/statm; 0 where unavailable).
double resident_mib();

/// Peak resident set size of this process so far, in MiB (getrusage).
double peak_resident_mib();

}  // namespace octb
