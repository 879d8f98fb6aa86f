import http.client, threading, time, sys
port=int(sys.argv[1]); slow=[]
def run(t):
    c=http.client.HTTPConnection('127.0.0.1',port,timeout=20)
    for k in range(40):
        v=(t*7+k)%19; lv=k%2
        t0=time.time()
        try:
            c.request('GET',[f'/api/level/{lv}/vdim_offset/{v}',f'/api/level/{lv}/view/{v}',f'/api/level/0/image/{v}/3.png',f'/api/level/0/mask/{v}.png',f'/api/level/{lv}/vdim_ref'][(k+t)%5]); r=c.getresponse(); b=r.read()
        except Exception as e:
            slow.append((t,k,'ERR '+repr(e))); c=http.client.HTTPConnection('127.0.0.1',port,timeout=20); continue
        dt=time.time()-t0
        if dt>2: slow.append((t,k,dt))
ths=[threading.Thread(target=run,args=(t,)) for t in range(6)]
t0=time.time()
[x.start() for x in ths]; [x.join() for x in ths]
print('done in',time.time()-t0,'slow/err:',slow)
