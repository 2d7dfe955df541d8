// Ranks over MPI when built with it (CHUTELAB_HAVE_MPI), otherwise the one-process versions.
#include "chutelab/dem/ranks.h"

#include <cstdlib>
#include <numeric>

#include "chutelab/core/error.h"

#ifdef CHUTELAB_HAVE_MPI
#include <mpi.h>
#endif

namespace chutelab::dem {

#ifdef CHUTELAB_HAVE_MPI

namespace {

bool Running() {
  int started = 0, ended = 0;
  MPI_Initialized(&started);
  MPI_Finalized(&ended);
  return started && !ended;
}

MPI_Comm Comm(int handle) { return MPI_Comm_f2c(handle); }

bool& SessionStarted() {
  static bool started = false;
  return started;
}

}  // namespace

Ranks Ranks::World() {
  Ranks r;
  if (!Running()) return r;
  r.handle_ = MPI_Comm_c2f(MPI_COMM_WORLD);
  MPI_Comm_rank(MPI_COMM_WORLD, &r.rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &r.size_);
  return r;
}

Ranks Ranks::Self() { return Ranks(); }

bool Ranks::Any(bool flag) const {
  if (size_ == 1) return flag;
  int in = flag ? 1 : 0, out = 0;
  MPI_Allreduce(&in, &out, 1, MPI_INT, MPI_MAX, Comm(handle_));
  return out != 0;
}

double Ranks::Max(double value) const {
  if (size_ == 1) return value;
  double out = 0;
  MPI_Allreduce(&value, &out, 1, MPI_DOUBLE, MPI_MAX, Comm(handle_));
  return out;
}

double Ranks::Min(double value) const {
  if (size_ == 1) return value;
  double out = 0;
  MPI_Allreduce(&value, &out, 1, MPI_DOUBLE, MPI_MIN, Comm(handle_));
  return out;
}

std::int64_t Ranks::Sum(std::int64_t value) const {
  if (size_ == 1) return value;
  std::int64_t out = 0;
  MPI_Allreduce(&value, &out, 1, MPI_INT64_T, MPI_SUM, Comm(handle_));
  return out;
}

void Ranks::Sum(std::vector<std::int64_t>& values) const {
  if (size_ == 1 || values.empty()) return;
  MPI_Allreduce(MPI_IN_PLACE, values.data(), static_cast<int>(values.size()), MPI_INT64_T, MPI_SUM,
                Comm(handle_));
}

void Ranks::Max(std::vector<double>& values) const {
  if (size_ == 1 || values.empty()) return;
  MPI_Allreduce(MPI_IN_PLACE, values.data(), static_cast<int>(values.size()), MPI_DOUBLE, MPI_MAX,
                Comm(handle_));
}

std::int64_t Ranks::ExclusiveSum(std::int64_t value) const {
  if (size_ == 1) return 0;
  std::int64_t out = 0;
  MPI_Exscan(&value, &out, 1, MPI_INT64_T, MPI_SUM, Comm(handle_));
  return rank_ == 0 ? 0 : out;
}

void Ranks::Broadcast(std::vector<double>& values) const {
  if (size_ == 1) return;
  int count = static_cast<int>(values.size());
  MPI_Bcast(&count, 1, MPI_INT, 0, Comm(handle_));
  values.resize(count);
  MPI_Bcast(values.data(), count, MPI_DOUBLE, 0, Comm(handle_));
}

std::vector<double> Ranks::Exchange(const std::vector<std::vector<double>>& outgoing,
                                    std::vector<int>* from) const {
  CHUTELAB_CHECK(static_cast<int>(outgoing.size()) == size_, "one outgoing buffer per rank");
  if (size_ == 1) {
    if (from) *from = {static_cast<int>(outgoing[0].size())};
    return outgoing[0];
  }
  std::vector<int> send_count(size_), send_at(size_), receive_count(size_), receive_at(size_);
  std::vector<double> send;
  for (int q = 0; q < size_; ++q) {
    send_count[q] = static_cast<int>(outgoing[q].size());
    send_at[q] = static_cast<int>(send.size());
    send.insert(send.end(), outgoing[q].begin(), outgoing[q].end());
  }
  MPI_Alltoall(send_count.data(), 1, MPI_INT, receive_count.data(), 1, MPI_INT, Comm(handle_));
  std::exclusive_scan(receive_count.begin(), receive_count.end(), receive_at.begin(), 0);
  std::vector<double> received(static_cast<std::size_t>(receive_at.back() + receive_count.back()));
  MPI_Alltoallv(send.data(), send_count.data(), send_at.data(), MPI_DOUBLE, received.data(),
                receive_count.data(), receive_at.data(), MPI_DOUBLE, Comm(handle_));
  if (from) *from = receive_count;
  return received;
}

std::vector<double> Ranks::Gather(const std::vector<double>& values, bool everywhere) const {
  if (size_ == 1) return values;
  int count = static_cast<int>(values.size());
  std::vector<int> counts(size_), at(size_);
  MPI_Allgather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, Comm(handle_));
  std::exclusive_scan(counts.begin(), counts.end(), at.begin(), 0);
  std::vector<double> out;
  if (everywhere || rank_ == 0) out.resize(static_cast<std::size_t>(at.back() + counts.back()));
  if (everywhere) {
    MPI_Allgatherv(values.data(), count, MPI_DOUBLE, out.data(), counts.data(), at.data(),
                   MPI_DOUBLE, Comm(handle_));
  } else {
    MPI_Gatherv(values.data(), count, MPI_DOUBLE, out.data(), counts.data(), at.data(), MPI_DOUBLE,
                0, Comm(handle_));
  }
  return out;
}

void Ranks::Trade(const std::vector<int>& send_rank, const std::vector<std::vector<double>>& send,
                  const std::vector<int>& receive_rank,
                  std::vector<std::vector<double>>& receive) const {
  if (size_ == 1) return;
  std::vector<MPI_Request> requests(receive_rank.size() + send_rank.size());
  std::size_t at = 0;
  for (std::size_t k = 0; k < receive_rank.size(); ++k) {
    MPI_Irecv(receive[k].data(), static_cast<int>(receive[k].size()), MPI_DOUBLE, receive_rank[k],
              7, Comm(handle_), &requests[at++]);
  }
  for (std::size_t k = 0; k < send_rank.size(); ++k) {
    MPI_Isend(send[k].data(), static_cast<int>(send[k].size()), MPI_DOUBLE, send_rank[k], 7,
              Comm(handle_), &requests[at++]);
  }
  MPI_Waitall(static_cast<int>(requests.size()), requests.data(), MPI_STATUSES_IGNORE);
}

void Ranks::TradeAnySize(const std::vector<int>& send_rank,
                         const std::vector<std::vector<double>>& send,
                         const std::vector<int>& receive_rank,
                         std::vector<std::vector<double>>& receive) const {
  if (size_ == 1) return;
  std::vector<MPI_Request> requests(send_rank.size());
  for (std::size_t k = 0; k < send_rank.size(); ++k) {
    MPI_Isend(send[k].data(), static_cast<int>(send[k].size()), MPI_DOUBLE, send_rank[k], 8,
              Comm(handle_), &requests[k]);
  }
  for (std::size_t k = 0; k < receive_rank.size(); ++k) {
    MPI_Status status;
    MPI_Probe(receive_rank[k], 8, Comm(handle_), &status);
    int count = 0;
    MPI_Get_count(&status, MPI_DOUBLE, &count);
    receive[k].resize(count);
    MPI_Recv(receive[k].data(), count, MPI_DOUBLE, receive_rank[k], 8, Comm(handle_),
             MPI_STATUS_IGNORE);
  }
  MPI_Waitall(static_cast<int>(requests.size()), requests.data(), MPI_STATUSES_IGNORE);
}

MpiSession::MpiSession(int* argc, char*** argv) {
  // Only under a launcher: OpenMPI's and MPICH's set these in every rank's environment.
  const bool launched =
      std::getenv("OMPI_COMM_WORLD_SIZE") || std::getenv("PMI_SIZE") || std::getenv("PMIX_RANK");
  if (!launched || Running()) return;
  int provided = 0;
  // Only the thread that runs the engine calls MPI (the threads work between the calls).
  MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided);
  SessionStarted() = true;
}

MpiSession::~MpiSession() {
  if (SessionStarted() && Running()) MPI_Finalize();
  SessionStarted() = false;
}

bool MpiSession::Distributed() { return Ranks::World().size() > 1; }

void MpiSession::AbortAll(int code) {
  if (Running()) MPI_Abort(MPI_COMM_WORLD, code);
}

#else  // one process

Ranks Ranks::World() { return Ranks(); }
Ranks Ranks::Self() { return Ranks(); }
bool Ranks::Any(bool flag) const { return flag; }
double Ranks::Max(double value) const { return value; }
double Ranks::Min(double value) const { return value; }
std::int64_t Ranks::Sum(std::int64_t value) const { return value; }
void Ranks::Sum(std::vector<std::int64_t>&) const {}
void Ranks::Max(std::vector<double>&) const {}
std::int64_t Ranks::ExclusiveSum(std::int64_t) const { return 0; }
void Ranks::Broadcast(std::vector<double>&) const {}
std::vector<double> Ranks::Exchange(const std::vector<std::vector<double>>& outgoing,
                                    std::vector<int>* from) const {
  if (from) *from = {static_cast<int>(outgoing.at(0).size())};
  return outgoing.at(0);
}
std::vector<double> Ranks::Gather(const std::vector<double>& values, bool) const { return values; }
void Ranks::Trade(const std::vector<int>&, const std::vector<std::vector<double>>&,
                  const std::vector<int>&, std::vector<std::vector<double>>&) const {}
void Ranks::TradeAnySize(const std::vector<int>&, const std::vector<std::vector<double>>&,
                         const std::vector<int>&, std::vector<std::vector<double>>&) const {}
MpiSession::MpiSession(int*, char***) {}
MpiSession::~MpiSession() = default;
bool MpiSession::Distributed() { return false; }
void MpiSession::AbortAll(int) {}

#endif

}  // namespace chutelab::dem
