// The processes a DEM run is spread over: MPI ranks when chutelab was built with MPI and started
// by an MPI launcher (mpirun), otherwise one. The engine splits its particles over them
// (docs/physics.md, "Ranks"); the collectives here are what it and RunScene need.
#pragma once

#include <cstdint>
#include <vector>

namespace chutelab::dem {

class Ranks {
 public:
  // Every process of the launch (MPI_COMM_WORLD), or this process alone without a launch.
  static Ranks World();
  // This process alone (MPI_COMM_SELF): a one-process engine beside a distributed one.
  static Ranks Self();

  int rank() const { return rank_; }
  int size() const { return size_; }
  bool root() const { return rank_ == 0; }

  // Collectives: every rank calls them in the same order, with the same arguments where noted.
  bool Any(bool flag) const;
  double Max(double value) const;
  double Min(double value) const;
  std::int64_t Sum(std::int64_t value) const;
  void Sum(std::vector<std::int64_t>& values) const;  // element-wise, in place
  void Max(std::vector<double>& values) const;        // element-wise, in place
  // The sum of `value` over the ranks before this one.
  std::int64_t ExclusiveSum(std::int64_t value) const;
  // Rank 0's values on every rank.
  void Broadcast(std::vector<double>& values) const;
  // outgoing[q] goes to rank q; returns what every rank sent here, in rank order, and (if
  // `from` is given) how many values came from each rank.
  std::vector<double> Exchange(const std::vector<std::vector<double>>& outgoing,
                               std::vector<int>* from = nullptr) const;
  // Every rank's values, in rank order, on rank 0 only (`everywhere`: on every rank).
  std::vector<double> Gather(const std::vector<double>& values, bool everywhere = false) const;
  // Point to point: send[k] goes to send_rank[k], receive[k] (sized by the caller) comes from
  // receive_rank[k]; each message sent here must be received there.
  void Trade(const std::vector<int>& send_rank, const std::vector<std::vector<double>>& send,
             const std::vector<int>& receive_rank, std::vector<std::vector<double>>& receive) const;
  // The same when the receiver does not know the sizes (receive[k] is resized to what came).
  void TradeAnySize(const std::vector<int>& send_rank, const std::vector<std::vector<double>>& send,
                    const std::vector<int>& receive_rank,
                    std::vector<std::vector<double>>& receive) const;

 private:
  int handle_ = 0;  // the communicator's MPI_Fint (0 without MPI)
  int rank_ = 0, size_ = 1;
};

// Starts MPI for the life of the object when the process was started by an MPI launcher (so
// that a plain `chutelab dem` never touches MPI), and ends it.
class MpiSession {
 public:
  MpiSession(int* argc, char*** argv);
  ~MpiSession();
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;
  // True while MPI is running with more than one rank.
  static bool Distributed();
  // Ends every rank with `code` (after an error on one rank the others would wait forever).
  static void AbortAll(int code);
};

}  // namespace chutelab::dem
